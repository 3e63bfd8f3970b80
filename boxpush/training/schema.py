"""Typed, validated settings of the training loop (``conf/train/``) and of where its scalars go
(``conf/logger/``); the defaults equal ``conf/train/default.yaml`` and ``conf/logger/tensorboard.yaml``
(tests/test_config.py), where each key is documented."""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import require

DEVICE = re.compile(r"cpu|cuda(:\d+)?")  # where the learners may live (checked against the machine by the trainer)


@dataclass
class TrainConfig:
    n_seeds: int = 1
    episodes: int = 16_000
    env_steps: int = 0
    eval_every_steps: int = 10_000
    eval_episodes: int = 10
    final_eval_episodes: int = 20
    log_every_steps: int = 1_000
    checkpoint_every_steps: int = 10_000
    threads: int = 1
    flush_denormal: bool = True
    progress: bool = True
    retire_finished: bool = True
    device: str = "cpu"

    def __post_init__(self) -> None:
        require(self.n_seeds >= 1, f"train.n_seeds must be >= 1, got {self.n_seeds}")
        require(self.episodes >= 1, f"train.episodes must be >= 1, got {self.episodes}")
        require(self.env_steps >= 0, f"train.env_steps must be >= 0 (0: no step budget), got {self.env_steps}")
        require(
            self.eval_every_steps >= 0, f"train.eval_every_steps must be >= 0 (0: off), got {self.eval_every_steps}"
        )
        require(self.eval_episodes >= 1, f"train.eval_episodes must be >= 1, got {self.eval_episodes}")
        require(
            self.final_eval_episodes >= 1, f"train.final_eval_episodes must be >= 1, got {self.final_eval_episodes}"
        )
        require(self.log_every_steps >= 1, f"train.log_every_steps must be >= 1, got {self.log_every_steps}")
        require(
            self.checkpoint_every_steps >= 0,
            f"train.checkpoint_every_steps must be >= 0 (0: off), got {self.checkpoint_every_steps}",
        )
        require(self.threads >= 0, f"train.threads must be >= 0 (0: torch's default), got {self.threads}")
        require(
            DEVICE.fullmatch(self.device) is not None,
            f"train.device must be cpu, cuda or cuda:<index>, got {self.device!r}",
        )


LOGGERS = ("tensorboard", "csv", "wandb", "mlflow")  # TorchRL's loggers (torchrl.record.loggers)
LOGGER_PACKAGES = {"wandb": "wandb", "mlflow": "mlflow"}  # what a backend needs beyond boxpush's own packages


@dataclass
class LoggerConfig:
    backend: str = "tensorboard"
    project: str = "boxpush"
    offline: bool = True
    tracking_uri: str | None = None

    def __post_init__(self) -> None:
        require(self.backend in LOGGERS, f"logger.backend must be one of {', '.join(LOGGERS)}, got {self.backend!r}")
        require(bool(self.project), "logger.project must not be empty")
        package = LOGGER_PACKAGES.get(self.backend)
        if package is not None:
            import importlib.util

            require(
                importlib.util.find_spec(package) is not None,
                f"logger={self.backend} needs the {package} package, which is not installed (pip install {package})",
            )
