"""What ``train.py`` does once Hydra has composed the config: validate, announce, train, report."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

from omegaconf import DictConfig

from ..env.schema import ConfigError


def versions() -> str:
    import pymunk
    import tensordict
    import torch
    import torchrl

    return (f"python {platform.python_version()}, torch {torch.__version__}, torchrl {torchrl.__version__}, "
            f"tensordict {tensordict.__version__}, pymunk {pymunk.version}")


def fail(message: str, code: int = 2):
    print(f"boxpush: error: {message}", file=sys.stderr)
    sys.exit(code)


def train_from_hydra(cfg: DictConfig) -> dict:
    from hydra.core.hydra_config import HydraConfig

    from ..config import to_run_config
    from ..learners.iql import NumericalError
    from .checkpoint import CheckpointError
    from .trainer import Trainer

    try:
        run_cfg = to_run_config(cfg)
    except ConfigError as exc:
        fail(f"bad configuration: {exc}")
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    overrides = [o for o in hc.overrides.task if not o.startswith("hydra.run.dir=")]
    print(f"boxpush: {versions()}")
    resume = " ".join(["python train.py", *overrides, f"hydra.run.dir={run_dir}"])
    print(f"boxpush: experiment {run_cfg.name!r}; to resume this run if interrupted:\n  {resume}")
    try:
        trainer = Trainer(run_cfg, run_dir)
        return trainer.run()
    except (CheckpointError, ConfigError, NumericalError) as exc:
        fail(str(exc))
