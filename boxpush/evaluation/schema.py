"""The schema of ``conf/transfer.yaml`` (``evaluate.py``'s keys, documented in ``conf/evaluate/default.yaml``):
types, ranges and defaults only, so that composing and checking a transfer config imports no torch."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..env.task import task_names
from ..errors import require


def kept_replicas(trained: int, top_k: int | None = None) -> int:
    """How many of a training size's ``trained`` replicas a matrix keeps: ``top_k``, or by default half of
    them, at least one (the paper keeps 50 of 100)."""
    return max(1, trained // 2) if top_k is None else top_k


@dataclass
class TransferConfig:
    sources: list = field(default_factory=list)
    train_sizes: list | None = None
    test_sizes: list = field(default_factory=lambda: list(range(1, 11)))
    top_k: int | None = None
    rotation_weight: float | None = None
    episodes: int = 100
    noise: list = field(default_factory=lambda: [0.0, 0.1])
    seed: int = 0
    test_task: str | None = None
    add_rows_from: list = field(default_factory=list)
    output_dir: str | None = None

    def __post_init__(self) -> None:
        require(len(self.sources) > 0, "sources is empty: give run folders, sweep folders or summary.json files")
        require(
            len(self.test_sizes) > 0 and all(int(j) >= 1 for j in self.test_sizes),
            f"test_sizes must be team sizes >= 1, got {list(self.test_sizes)}",
        )
        if self.train_sizes is not None:
            require(
                len(self.train_sizes) > 0 and all(int(i) >= 1 for i in self.train_sizes),
                f"train_sizes must be team sizes >= 1, got {list(self.train_sizes)}",
            )
        require(self.top_k is None or self.top_k >= 1, f"top_k must be >= 1 (or null for half), got {self.top_k}")
        require(self.episodes >= 2, f"episodes must be >= 2 (a standard error needs two), got {self.episodes}")
        require(
            len(self.noise) > 0 and all(0 <= float(p) <= 1 for p in self.noise),
            f"noise levels must lie in [0, 1], got {list(self.noise)}",
        )
        require(0 <= self.seed < 2**64, f"seed must be in [0, 2**64 - 1] (what torch takes), got {self.seed}")
        require(
            self.test_task is None or self.test_task in task_names() or str(self.test_task).endswith((".yaml", ".yml")),
            f"test_task must be a task of conf/task/ ({', '.join(task_names())}), a task YAML file or null, "
            f"got {self.test_task!r}",
        )
        require(
            all(str(f).endswith(".json") for f in self.add_rows_from),
            f"add_rows_from takes transfer.json files of earlier evaluations, got {list(self.add_rows_from)}",
        )
