"""The typed schema of ``conf/``: registered with Hydra's ConfigStore as ``run_schema``.

``conf/config.yaml`` lists ``run_schema`` first in its defaults, so every YAML group merges onto these
dataclasses: an unknown key or a wrong type fails at composition with Hydra's message naming the key.
:func:`to_run_config` then builds the dataclasses, whose ``__post_init__`` checks every range.
The schemas of the parts live beside what they configure (``env/schema.py``, ``learners/schema.py``,
``training/schema.py``, ``evaluation/schema.py``); this module owns the run schema that gathers them, and
re-exports the error every schema raises (``boxpush/errors.py``). It and the schemas import no torch, so
that composing (and ``--help``) stays fast.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import secrets
from dataclasses import asdict, dataclass

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .design.schema import DesignSearchConfig
from .env.schema import EnvConfig, RewardConfig
from .env.task import TaskConfig, check_in_arena
from .errors import ConfigError, require
from .evaluation.schema import TransferConfig
from .learners.schema import SCHEMAS, AlgoConfig
from .training.schema import LoggerConfig, TrainConfig

__all__ = [
    "AlgoConfig",
    "ConfigError",
    "EnvConfig",
    "LoggerConfig",
    "RewardConfig",
    "RunConfig",
    "TaskConfig",
    "TrainConfig",
    "register",
    "to_run_config",
]

EVAL_SEED_OFFSET = 1_000_003  # test worlds draw their start jitter apart from the training worlds
SEED_MAX = 2**64 - 1 - EVAL_SEED_OFFSET  # torch seeds are < 2**64, and the test worlds add the offset


def _non_finite(tree, prefix: str = "") -> list[str]:
    """Keys of every float (or float in a list) that is inf or NaN."""
    bad = []
    for k, v in tree.items():
        values = v if isinstance(v, (list, tuple)) else [v]
        if isinstance(v, dict):
            bad += _non_finite(v, f"{prefix}{k}.")
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):  # e.g. task.obstacles
            for i, x in enumerate(v):
                bad += _non_finite(x, f"{prefix}{k}[{i}].")
        elif any(isinstance(x, float) and not math.isfinite(x) for x in values):
            bad.append(f"{prefix}{k} ({v})")
    return bad


@dataclass
class RunConfig:
    """The whole run: what ``conf/config.yaml`` composes."""

    env: EnvConfig
    task: TaskConfig
    reward: RewardConfig
    algo: AlgoConfig
    train: TrainConfig
    seed: int = 0
    name: str = "run"
    logger: LoggerConfig = dataclasses.field(default_factory=LoggerConfig)

    def __post_init__(self) -> None:
        require(
            0 <= self.seed <= SEED_MAX,
            f"seed must be in [0, {SEED_MAX}] (torch takes seeds below 2**64 and the "
            f"test worlds add {EVAL_SEED_OFFSET}), got {self.seed}",
        )
        bad = _non_finite(asdict(self))  # an infinite learning rate or weight only shows as NaN losses later
        require(not bad, f"every number must be finite: {', '.join(bad)}")
        check_in_arena(self.task, self.env.arena_size)
        require(
            self.reward.credit == "shared" or self.algo.name == "iql",
            f"reward.credit={self.reward.credit} gives each agent its own reward, which only independent learners "
            f"(algo=iql) learn from; algo={self.algo.name} learns a joint value from the team reward",
        )
        require(
            self.train.device == "cpu" or getattr(self.algo, "update", None) != "native",
            f"algo.update=native is compiled CPU code; with train.device={self.train.device} use algo.update=auto "
            "(the fused update there) or fused",
        )
        budget, eps_steps = self.train.env_steps, getattr(self.algo, "eps_steps", 0)
        require(
            not budget or budget >= eps_steps,
            f"train.env_steps ({budget:,}) ends before ε is annealed (algo.eps_steps={eps_steps:,}): the run "
            "would stop while still exploring; give a larger budget or a shorter algo.eps_steps",
        )
        starts = getattr(self.algo, "learning_starts", 0)
        require(
            not budget or budget > starts,
            f"train.env_steps ({budget:,}) ends before the first update (algo.learning_starts={starts:,})",
        )
        gamma = self.reward.shaping_gamma
        require(
            gamma is None or gamma == self.algo.gamma,  # (also unshaped: a set key must mean what it says)
            f"reward.shaping_gamma ({gamma}) differs from algo.gamma ({self.algo.gamma}): potential-based "
            "shaping leaves the optimal policy unchanged only under the learner's discount; leave it null",
        )

    @property
    def run_reward(self) -> RewardConfig:
        """The reward the run's envs compute: ``reward`` with a null ``shaping_gamma`` set to ``algo.gamma``."""
        return self.reward.with_gamma(self.algo.gamma)


def register() -> None:
    cs = ConfigStore.instance()
    cs.store(name="run_schema", node=RunConfig)
    cs.store(name="transfer_schema", node=TransferConfig)
    cs.store(name="design_search_schema", node=DesignSearchConfig)
    for name, schema in SCHEMAS.items():  # conf/algo/<name>.yaml lists <name>_schema in its defaults
        cs.store(group="algo", name=f"{name}_schema", node=schema)
    # A short random token for folder names, drawn once per launch: cached resolvers are copied from the
    # launching config into every job's config by Hydra, so all jobs of a sweep agree on it.
    OmegaConf.register_new_resolver("boxpush_token", lambda: secrets.token_hex(2), use_cache=True, replace=True)


def _unknown_keys(node: DictConfig, prefix: str = "") -> list[str]:
    """Keys of ``node`` (recursively) that its dataclass does not declare. Hydra refuses such a key in an
    override, but ``+key=value`` adds it anyway, and ``OmegaConf.to_object`` then drops it without a word."""
    kind = OmegaConf.get_type(node)
    fields = [f.name for f in dataclasses.fields(kind)] if dataclasses.is_dataclass(kind) else None
    bad = []
    for key in node.keys():
        path = f"{prefix}{key}"
        if fields is not None and key not in fields:
            close = difflib.get_close_matches(str(key), fields, 1)
            bad.append(path + (f" (did you mean {prefix}{close[0]}?)" if close else ""))
        elif isinstance(child := node._get_node(key), DictConfig):
            bad += _unknown_keys(child, f"{path}.")
    return bad


def to_schema(cfg: DictConfig, schema: type, what: str):
    """The validated dataclass ``schema`` of a composed config (raises ConfigError naming the bad key);
    ``what`` names the schema that ``cfg``'s primary config must list first."""
    unknown = _unknown_keys(cfg)
    if unknown:
        raise ConfigError(f"unknown key{'s' if len(unknown) > 1 else ''}: {', '.join(unknown)}")
    try:
        obj = OmegaConf.to_object(cfg)
    except ConfigError:
        raise
    except (
        OmegaConfBaseException
    ) as exc:  # omegaconf's own validation errors (types, missing values); a bug keeps its traceback
        raise ConfigError(str(exc).splitlines()[0]) from exc
    if not isinstance(obj, schema):
        raise ConfigError(f"the configuration does not use its schema (its primary config must list {what} first)")
    return obj


def to_run_config(cfg: DictConfig) -> RunConfig:
    """The validated RunConfig of a composed ``conf/config.yaml``."""
    return to_schema(cfg, RunConfig, "run_schema")
