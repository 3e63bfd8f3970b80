"""What a run writes as it goes: per-episode records, the scalars (for the logger of ``loggers.py``), the
progress bar.

* ``episodes.csv``: one row per finished training episode of every replica (replica, episode, step, length,
  each reward term, the team's return, return minus R_rot, the least and greatest of the agents' own returns,
  score, success, wall). Figures are drawn from it.
* Scalars (TensorBoard's ``tb/`` by default): ``train/*`` episode statistics, ``eval/*`` periodic greedy
  scores, ``time/*`` throughput, against env steps. Each ``X`` is the mean over replicas and ``X_se`` its standard error
  (each replica first averages its own episodes of the logging window), so one curve summarises S runs;
  ``X_se`` is left out of a window in which fewer than two replicas report (one value has no spread; a NaN
  would break TensorBoard's curve, where a gap does not), e.g. once all but one replica retired.
* A tqdm bar over the episodes of all replicas; tqdm disables itself when stderr is not a terminal.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import shlex
import sys
from pathlib import Path

import torch

from ..env.rewards import TERMS
from ..errors import BoxpushError
from ..stats import mean_and_se

# total is the team reward's return; agent_return_min/max the smallest and largest of the agents' own returns
# (each agent's reward summed: the team's under reward.credit=shared, when all three are equal)
COLUMNS = (
    "replica",
    "episode",
    "step",
    "length",
    *TERMS,
    "total",
    "total_minus_rotation",
    "agent_return_min",
    "agent_return_max",
    "score",
    "success",
    "wall",
    "angular_speed",
)
# columns added after runs already wrote records, and how a reader (analysis/curves.py) fills them in an older
# run's file: another column's value (every agent's return was the team's) or a constant (an older run had no
# shaping terms; it did not record the box's angular speed). A run resumes only with today's COLUMNS.
ADDED_LATER = {
    "potential_distance": "0",
    "potential_orientation": "0",
    "agent_return_min": "total",
    "agent_return_max": "total",
    "angular_speed": "nan",
}
# the columns an archived run keeps (``analysis.archive``): those the Fig. 4 report and the training table read
ARCHIVED_COLUMNS = (
    "replica",
    "episode",
    "length",
    "rotation",
    "total",
    "total_minus_rotation",
    "score",
    "angular_speed",
)
# written as integers: indices, counts, and the per-episode sums of the flags success and wall (steps touching
# a wall); every other column is a sum of rewards, or angular_speed (the box's mean |ω| over the episode's
# steps, rad/s), written with 6 significant digits
INTEGER_COLUMNS = frozenset({"replica", "episode", "step", "length", "success", "wall"})
# TensorBoard's train/<tag> of each episode statistic, and the column of episodes.csv it averages
SCALARS = {
    "return": "total",
    **{k: k for k in TERMS},
    "return_minus_rotation": "total_minus_rotation",
    "agent_return_min": "agent_return_min",
    "agent_return_max": "agent_return_max",
    "score": "score",
    "success": "success",
    "length": "length",
    "angular_speed": "angular_speed",
}


class RecordsError(BoxpushError, RuntimeError):
    pass


def archived_layout(header: tuple) -> bool:
    """Whether ``header`` is that of an archived run's records: some of ``COLUMNS``, in order, with the replica
    and the episode (``ARCHIVED_COLUMNS`` today; an archive written before a change to it stays readable)."""
    return header == tuple(c for c in COLUMNS if c in header) and {"replica", "episode"} <= set(header)


def known_layout(header: tuple) -> bool:
    """Whether ``header`` is that of episode records: ``COLUMNS``, or an older file's (``COLUMNS`` in order,
    without some of ``ADDED_LATER``)."""
    return header == tuple(c for c in COLUMNS if c in header) and set(COLUMNS) - set(header) <= set(ADDED_LATER)


class EpisodeRecords:
    """Append-only CSV of finished episodes.

    It keeps a running SHA-256 of every byte it wrote, its row count and its last (replica, episode), and
    :meth:`sync` returns them for the checkpoint; :meth:`resume` checks the file against them, drops rows
    written after that checkpoint, and refuses a file that was cut short, replaced or damaged.
    """

    def __init__(self, path: Path, fresh: bool = True):
        self.path = Path(path)
        # a resumed run's file is opened without truncating it; resume() checks it before anything is written
        self._file = open(self.path, "r+" if not fresh and self.path.exists() else "w", newline="")
        self._hash = hashlib.sha256()
        self.rows, self.last = 0, None
        if fresh:
            self._emit([COLUMNS])
            self.rows = 0
            self._file.flush()

    def _emit(self, rows) -> None:
        buf = io.StringIO()
        csv.writer(buf).writerows(rows)
        text = buf.getvalue()
        self._file.write(text)
        self._hash.update(text.encode())

    def write(self, episodes: dict[str, torch.Tensor]) -> None:
        """One row per finished episode: ``episodes`` maps every name of ``COLUMNS`` to its values ``[k]``."""
        columns = [
            [int(x) for x in episodes[c].tolist()]
            if c in INTEGER_COLUMNS
            else [f"{x:.6g}" for x in episodes[c].double().tolist()]
            for c in COLUMNS
        ]
        rows = list(zip(*columns))
        if rows:
            self._emit(rows)
            self.rows += len(rows)
            self.last = [rows[-1][0], rows[-1][1]]

    def sync(self) -> dict:
        """Flush to disk; returns what a checkpoint stores to verify the file on resume."""
        self._file.flush()
        os.fsync(self._file.fileno())
        return {"size": self._file.tell(), "rows": self.rows, "last": self.last, "sha256": self._hash.hexdigest()}

    def resume(self, saved: dict) -> None:
        """Check the file against a checkpoint's ``saved`` (see :meth:`sync`) and drop the rows written
        after it (they will be written again)."""
        size = int(saved["size"])
        problem = None
        with open(self.path, "rb") as f:
            head = f.read(size)
        if len(head) < size:
            problem = f"it holds {len(head):,} bytes, the checkpoint recorded {size:,}"
        elif hashlib.sha256(head).hexdigest() != saved["sha256"]:
            problem = "its content differs from what the run wrote"
        else:
            try:
                rows = list(csv.reader(io.StringIO(head.decode(), newline="")))
            except (UnicodeDecodeError, csv.Error) as exc:
                rows, problem = [], f"it is not readable CSV ({exc})"
            header = tuple(rows[0]) if rows else ()
            if problem is None and (header != COLUMNS or any(len(r) != len(header) for r in rows[1:])):
                problem = "its header or rows are not those of boxpush episode records"
            elif problem is None and len(rows) - 1 != saved["rows"]:
                problem = f"it holds {len(rows) - 1:,} episodes, the checkpoint recorded {saved['rows']:,}"
            elif (
                problem is None and saved["last"] is not None and [int(x) for x in rows[-1][:2]] != list(saved["last"])
            ):
                problem = f"its last episode is (replica, episode) {tuple(rows[-1][:2])}, the checkpoint's {tuple(saved['last'])}"
        if problem is not None:
            raise RecordsError(
                f"{self.path} does not match the run's checkpoint: {problem}; put back the original "
                "file, or start the run in a new folder"
            )
        self._file.flush()
        self._file.truncate(size)
        self._file.seek(size)
        self._hash = hashlib.sha256(head)
        self.rows, self.last = int(saved["rows"]), saved["last"]

    def close(self) -> None:
        self._file.close()


class Scalars:
    """Accumulates a window of finished episodes per replica and logs their replica-mean ± SE."""

    def __init__(self, logger, n_replicas: int, columns: dict[str, str] = SCALARS):
        """``columns``: each logged tag and the episode column it averages."""
        self.logger, self.S, self.columns = logger, n_replicas, columns
        self.keys = tuple(columns)
        self.reset()

    def reset(self) -> None:
        self.sums = torch.zeros(self.S, len(self.keys), dtype=torch.float64)
        self.counts = torch.zeros(self.S, dtype=torch.float64)

    def state_dict(self) -> dict:
        """The open window (episodes since the last flush): a checkpoint between two logging steps keeps it, so
        the resumed run's next point averages the same episodes as an uninterrupted run's."""
        return {"keys": self.keys, "sums": self.sums.clone(), "counts": self.counts.clone()}

    def load_state_dict(self, state: dict) -> None:
        if tuple(state["keys"]) != self.keys:
            raise ValueError(f"the saved window holds other columns ({state['keys']})")
        self.sums.copy_(state["sums"])
        self.counts.copy_(state["counts"])

    def add(self, replicas: torch.Tensor, episodes: dict[str, torch.Tensor]) -> None:
        """k episodes that finished in ``replicas [k]``: ``episodes`` maps column names to values ``[k]``."""
        values = torch.stack([episodes[c].double() for c in self.columns.values()], -1)
        self.sums.index_add_(0, replicas, values)
        self.counts.index_add_(0, replicas, torch.ones(len(replicas), dtype=torch.float64))

    def flush(self, step: int, prefix: str = "train") -> dict[str, float]:
        have = self.counts > 0
        out = {}
        if have.any():
            means = self.sums[have] / self.counts[have, None]
            for j, key in enumerate(self.keys):
                m, se = mean_and_se(means[:, j])
                out[key] = m
                if self.logger is not None:
                    self.logger.log_scalar(f"{prefix}/{key}", m, step)
                    if math.isfinite(se):  # (fewer than two replicas in this window: no spread to show)
                        self.logger.log_scalar(f"{prefix}/{key}_se", se, step)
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


def command(name: str) -> str:
    """How to call ``name`` (``python`` or a console script such as ``tensorboard``) with the interpreter
    that runs this process, for the hints a run prints: a virtualenv the README never activates must still
    be the one the hint names. Relative to the working folder when it lies inside it."""
    exe = Path(sys.executable)
    path = exe if name == "python" else exe.with_name(name)
    if not path.exists():
        return name
    try:
        return shlex.quote(str(path.relative_to(Path.cwd())))
    except ValueError:
        return shlex.quote(str(path))
