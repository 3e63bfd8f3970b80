"""The ``algo`` group's schemas: what every learner shares with the paper's Table 2, and each algorithm's own
keys (``conf/algo/<name>.yaml`` lists ``<name>_schema`` first). Types, ranges and defaults only; the learners
live in ``iql.py`` and ``joint.py``, and ``registry.py`` pairs each schema with its learner."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import require

UPDATES = ("auto", "native", "fused", "autograd")


@dataclass
class AlgoConfig:
    """What every learner here shares with the paper's Table 2 (the ``algo`` group's common keys). Each
    algorithm's preset (``conf/algo/<name>.yaml``) is a subclass; ``name`` says which, and is fixed by it."""

    name: str = ""
    hidden: list = field(default_factory=lambda: [64, 128])
    gamma: float = 0.99
    lr: float = 1e-3
    buffer_size: int = 1000
    batch_size: int = 32
    learning_starts: int = 32
    eps_init: float = 1.0
    eps_end: float = 0.01
    eps_steps: int = 250_000
    target_update_steps: int = 200

    def __post_init__(self) -> None:
        own = type(self).__dataclass_fields__["name"].default
        require(bool(own), "algo: choose an algorithm preset (algo=iql, algo=vdn or algo=qmix)")
        require(
            self.name == own,
            f"algo.name is {own!r} in this preset, got {self.name!r}; choose the algorithm "
            f"with algo={self.name} instead",
        )
        require(
            len(self.hidden) == 2 and all(int(h) >= 1 for h in self.hidden),
            f"algo.hidden must be two positive layer widths, got {list(self.hidden)}",
        )
        self.hidden = [int(h) for h in self.hidden]
        require(0 <= self.gamma <= 1, f"algo.gamma must be in [0, 1], got {self.gamma}")
        require(self.lr > 0, f"algo.lr must be positive, got {self.lr}")
        require(self.buffer_size >= 1, f"algo.buffer_size must be >= 1, got {self.buffer_size}")
        require(self.batch_size >= 1, f"algo.batch_size must be >= 1, got {self.batch_size}")
        require(
            self.batch_size <= self.buffer_size,
            f"algo.batch_size ({self.batch_size}) must not exceed algo.buffer_size ({self.buffer_size})",
        )
        require(
            self.batch_size <= self.learning_starts <= self.buffer_size,
            f"algo.learning_starts ({self.learning_starts}) must lie in [batch_size, buffer_size] = [{self.batch_size}, {self.buffer_size}]",
        )
        for key in ("eps_init", "eps_end"):
            require(0 <= getattr(self, key) <= 1, f"algo.{key} must be in [0, 1], got {getattr(self, key)}")
        require(
            self.eps_end <= self.eps_init,
            f"algo.eps_end ({self.eps_end}) must not exceed algo.eps_init ({self.eps_init})",
        )
        require(self.eps_steps >= 1, f"algo.eps_steps must be >= 1, got {self.eps_steps}")
        require(self.target_update_steps >= 1, f"algo.target_update_steps must be >= 1, got {self.target_update_steps}")


@dataclass
class IQLConfig(AlgoConfig):
    """Independent Q-learning (the paper's method): ``conf/algo/iql.yaml``."""

    name: str = "iql"
    double_dqn: bool = False
    update: str = "auto"

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.update in UPDATES, f"algo.update must be one of {', '.join(UPDATES)}, got {self.update!r}")
        if self.update == "native":
            from .native import unavailable_reason  # builds the kernel: only when asked for by name

            reason = unavailable_reason(self.hidden)
            require(
                not reason, f"algo.update=native is not available here: {reason} (algo.update=auto falls back to fused)"
            )


# direct: the team loss from the stacked networks' own forward and the mixer, by autograd; torchrl: TorchRL's
# QMixerLoss, the reference it is tested against (the same numbers; its per-call bookkeeping made a whole
# update 2-3x slower at the sizes trained here)
JOINT_UPDATES = ("direct", "torchrl")
JOINT_OPTIMIZERS = ("adam", "rmsprop")


@dataclass
class JointConfig(AlgoConfig):
    """What VDN and QMIX share beyond Table 2."""

    update: str = "direct"
    optimizer: str = "adam"

    def __post_init__(self) -> None:
        super().__post_init__()
        require(
            self.update in JOINT_UPDATES, f"algo.update must be one of {', '.join(JOINT_UPDATES)}, got {self.update!r}"
        )
        require(
            self.optimizer in JOINT_OPTIMIZERS,
            f"algo.optimizer must be one of {', '.join(JOINT_OPTIMIZERS)}, got {self.optimizer!r}",
        )


@dataclass
class VDNConfig(JointConfig):
    """Value decomposition networks: ``conf/algo/vdn.yaml``."""

    name: str = "vdn"


@dataclass
class QMIXConfig(JointConfig):
    """QMIX: ``conf/algo/qmix.yaml``."""

    name: str = "qmix"
    mixing_embed_dim: int = 32

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.mixing_embed_dim >= 1, f"algo.mixing_embed_dim must be >= 1, got {self.mixing_embed_dim}")


SCHEMAS: dict[str, type[AlgoConfig]] = {"iql": IQLConfig, "vdn": VDNConfig, "qmix": QMIXConfig}
