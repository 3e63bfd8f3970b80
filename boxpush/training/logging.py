"""What a run writes as it goes: per-episode records, TensorBoard scalars, the progress bar.

* ``episodes.csv``: one row per finished training episode of every replica (replica, episode, step, length,
  each reward term, return, return minus R_rot, score, success, wall). Figures are drawn from it.
* TensorBoard (``tb/``): ``train/*`` episode statistics, ``eval/*`` periodic greedy scores, ``time/*``
  throughput, against env steps. Each ``X`` is the mean over replicas and ``X_se`` its standard error
  (each replica first averages its own episodes of the logging window), so one curve summarises S runs.
* A tqdm bar over the episodes of all replicas; tqdm disables itself when stderr is not a terminal.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import torch

COLUMNS = ("replica", "episode", "step", "length", "distance", "rotation", "collision", "goal",
           "total", "total_minus_rotation", "score", "success", "wall")


class EpisodeRecords:
    """Append-only CSV of finished episodes; ``truncate`` rolls it back to a checkpoint's size."""

    def __init__(self, path: Path):
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._file = open(self.path, "a", newline="")
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(COLUMNS)
            self._file.flush()

    def write(self, rows: list[list]) -> None:
        self._csv.writerows(rows)

    def sync(self) -> int:
        """Flush to disk; returns the file size to store in a checkpoint."""
        self._file.flush()
        os.fsync(self._file.fileno())
        return self._file.tell()

    def truncate(self, size: int) -> None:
        """Drop rows written after the checkpoint we resume from (they will be written again)."""
        self._file.flush()
        self._file.truncate(size)
        self._file.seek(size)

    def close(self) -> None:
        self._file.close()


def mean_and_se(per_replica: torch.Tensor) -> tuple[float, float]:
    """Mean over replicas and its standard error (0 for a single replica)."""
    x = per_replica.double()
    m = x.mean().item()
    se = (x.std(unbiased=True) / math.sqrt(x.numel())).item() if x.numel() > 1 else 0.0
    return m, se


class Scalars:
    """Accumulates a window of finished episodes per replica and logs their replica-mean ± SE."""

    def __init__(self, writer, n_replicas: int, keys: tuple[str, ...]):
        self.writer, self.S, self.keys = writer, n_replicas, keys
        self.reset()

    def reset(self) -> None:
        self.sums = torch.zeros(self.S, len(self.keys), dtype=torch.float64)
        self.counts = torch.zeros(self.S, dtype=torch.float64)

    def add(self, replicas: torch.Tensor, values: torch.Tensor) -> None:
        """``values [k, len(keys)]`` of k episodes that finished in ``replicas [k]``."""
        self.sums.index_add_(0, replicas, values.double())
        self.counts.index_add_(0, replicas, torch.ones(len(replicas), dtype=torch.float64))

    def flush(self, step: int, prefix: str = "train") -> dict[str, float]:
        have = self.counts > 0
        out = {}
        if have.any():
            means = self.sums[have] / self.counts[have, None]
            for j, key in enumerate(self.keys):
                m, se = mean_and_se(means[:, j])
                out[key] = m
                if self.writer is not None:
                    self.writer.add_scalar(f"{prefix}/{key}", m, step)
                    self.writer.add_scalar(f"{prefix}/{key}_se", se, step)
        self.reset()
        return out


def flatten_config(d: dict, prefix: str = "") -> dict:
    """Nested config → flat {"a.b": scalar-or-str} for TensorBoard's hparams."""
    flat = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(flatten_config(v, key + "."))
        elif isinstance(v, (bool, int, float, str)):
            flat[key] = v
        elif v is None:
            flat[key] = "None"
        else:
            flat[key] = str(v)
    return flat
