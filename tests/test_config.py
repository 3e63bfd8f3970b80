"""Each default is defined once: the YAML files of conf/ (what users read and override) and the dataclasses
behind them (what the Python API uses) must agree, value for value."""

import dataclasses
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from boxpush.config import ConfigError, LoggerConfig, TrainConfig
from boxpush.env import EnvConfig, RewardConfig
from boxpush.env.schema import reward_names, reward_preset
from boxpush.learners.schema import IQLConfig, QMIXConfig, VDNConfig

CONF = Path(__file__).resolve().parents[1] / "conf"


def defaults(schema) -> dict:
    return {f.name: getattr(schema(), f.name) for f in dataclasses.fields(schema)}


@pytest.mark.parametrize(
    "schema, file",
    [
        (EnvConfig, "env/default.yaml"),
        (IQLConfig, "algo/iql.yaml"),
        (VDNConfig, "algo/vdn.yaml"),
        (QMIXConfig, "algo/qmix.yaml"),
        (TrainConfig, "train/default.yaml"),
        (LoggerConfig, "logger/tensorboard.yaml"),
        (RewardConfig, "reward/full.yaml"),
    ],
)
def test_yaml_defaults_equal_the_dataclass_defaults(schema, file):
    yaml = OmegaConf.to_container(OmegaConf.load(CONF / file))
    yaml.pop("defaults", None)  # the schema a preset names (Hydra's defaults list), not a key of its own
    assert yaml == defaults(schema), {k: (yaml.get(k), v) for k, v in defaults(schema).items() if yaml.get(k) != v}


def test_reward_presets_of_the_python_api_are_the_yaml_presets():
    """reward_preset reads the YAML files as Hydra composes them: each preset is full.yaml with its own keys on top."""
    files = {p.stem: p for p in (CONF / "reward").glob("*.yaml")}
    assert set(files) == set(reward_names()) >= {"full", "no_rotation", "difference", "potential", "goal_only"}
    full = OmegaConf.load(files["full"])
    for name, path in files.items():
        preset = OmegaConf.merge(full, {k: v for k, v in OmegaConf.load(path).items() if k != "defaults"})
        assert OmegaConf.to_container(preset) == dataclasses.asdict(reward_preset(name)), name
    assert reward_preset("difference").credit == "difference" and reward_preset("potential").shaped
    assert reward_preset(str(files["no_rotation"])).rotation == 0.0  # a file's path works too
    with pytest.raises(ConfigError, match="unknown reward preset 'nope'; known: difference, full"):
        reward_preset("nope")


def test_every_error_meant_for_the_user_is_a_boxpush_error():
    """Entry points catch one class and print one line; a bug (anything else) keeps its traceback."""
    from boxpush.analysis.episode import VideoError
    from boxpush.errors import BoxpushError, ConfigError
    from boxpush.evaluation.sources import EvaluationError
    from boxpush.learners.iql import NumericalError
    from boxpush.training.checkpoint import CheckpointError, RunLocked
    from boxpush.training.logging import RecordsError
    from boxpush.training.resources import ResourceError

    for cls in (ConfigError, VideoError, EvaluationError, NumericalError, CheckpointError, RunLocked, RecordsError):
        assert issubclass(cls, BoxpushError), cls
    assert issubclass(ResourceError, BoxpushError) and issubclass(ConfigError, ValueError)
