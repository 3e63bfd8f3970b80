"""The scalar loggers (TorchRL's, ``logger=``): what each writes, an interrupted run's scalars equal to an
uninterrupted one's, and a backend that cannot run refused at start-up."""

import csv
import importlib.util
from dataclasses import replace

import helpers
import pytest

from boxpush.config import ConfigError, LoggerConfig
from boxpush.training import loggers
from boxpush.training.trainer import Trainer


def config(backend: str):
    # checkpoints between logging steps (every 20 and 25 steps): the window of episodes that ended since the
    # last logging step must survive a resume
    cfg = helpers.short_run_config(seeds=2, episodes=10, checkpoint_every=20)
    train = replace(cfg.train, log_every_steps=25, eval_every_steps=40)
    return replace(cfg, train=train, logger=LoggerConfig(backend=backend))


def tensorboard_scalars(run) -> dict:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run / loggers.TENSORBOARD_DIR), size_guidance={"scalars": 0}).Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def csv_scalars(run) -> dict:
    folder = run / loggers.CSV_DIR / "scalars"
    out = {}
    for path in sorted(folder.rglob("*.csv")):
        rows = list(csv.reader(path.read_text().splitlines()))
        out[path.relative_to(folder).with_suffix("").as_posix()] = [(int(s), float(v)) for s, v in rows]
    return out


READ = {"tensorboard": tensorboard_scalars, "csv": csv_scalars}


@pytest.mark.parametrize("backend", ["tensorboard", "csv"])
def test_a_killed_and_resumed_run_logs_the_scalars_of_an_uninterrupted_one(backend, tmp_path):
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    Trainer(config(backend), whole, log=lambda *_: None).run()
    killed = helpers.run_until_checkpoints(broken, 3, config(backend))
    logged_past_checkpoint = killed.step  # the kill came after the 3rd checkpoint: scalars were logged up to it
    Trainer(config(backend), broken, log=lambda *_: None).run()
    a, b = READ[backend](whole), READ[backend](broken)
    clock = lambda tags: {t: v for t, v in tags.items() if not t.startswith("time/")}  # wall-clock rates differ
    assert {"train/return", "train/return_se", "train/epsilon", "eval/score", "final/score"} <= set(a)
    assert set(a) == set(b) and clock(a) == clock(b)
    assert max(s for s, _ in a["train/epsilon"]) > logged_past_checkpoint  # the comparison spans the resume
    # the time rates are there once per logging step, none twice
    assert [s for s, _ in a["time/env_steps_per_s"]] == [s for s, _ in b["time/env_steps_per_s"]]


def test_each_backend_writes_where_the_run_says_and_one_that_cannot_run_is_refused(tmp_path):
    cfg = config("csv")
    Trainer(cfg, tmp_path / "run", log=lambda *_: None).run()
    assert not (tmp_path / "run" / loggers.TENSORBOARD_DIR).exists()
    hparams = (tmp_path / "run" / loggers.CSV_DIR / "texts" / "hparams0.txt").read_text()
    assert "train.n_seeds: 2" in hparams and "logger.backend: csv" in hparams
    assert str(tmp_path / "run" / loggers.CSV_DIR / "scalars") in loggers.where(cfg.logger, tmp_path / "run")
    with pytest.raises(ConfigError, match="logger.backend must be one of tensorboard, csv, wandb, mlflow, got 'tb'"):
        LoggerConfig(backend="tb")
    for backend in ("wandb", "mlflow"):
        if importlib.util.find_spec(backend) is None:
            with pytest.raises(
                ConfigError, match=f"logger={backend} needs the {backend} package.*pip install {backend}"
            ):
                LoggerConfig(backend=backend)
