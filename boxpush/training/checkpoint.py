"""Atomic checkpoints and the final-networks file.

A checkpoint is written to a temporary file in the same folder, flushed to disk, and then renamed over the
old one (``os.replace`` is atomic), after the old one has been kept as ``checkpoint.prev.pt``. A crash at any
moment therefore leaves a complete ``checkpoint.pt`` or, failing that, a complete ``checkpoint.prev.pt``.
Loading verifies a completion marker and falls back to the previous file with a message naming the bad one.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import torch

CHECKPOINT = "checkpoint.pt"
PREVIOUS = "checkpoint.prev.pt"
FINAL = "final_networks.pt"
FINAL_FORMAT = "boxpush.final_networks/1"
_MARK = "boxpush.checkpoint/1"


class CheckpointError(RuntimeError):
    pass


# Fault injection for the reliability tests: BOXPUSH_FAULT=kill-in-save:K makes the K-th checkpoint write of
# this process SIGKILL itself half way through writing its temporary file.
_FAULT = os.environ.get("BOXPUSH_FAULT", "")
_saves = 0


def _maybe_die_mid_write(f) -> None:
    global _saves
    _saves += 1
    if _FAULT.startswith("kill-in-save:") and _saves == int(_FAULT.split(":")[1]):
        f.flush()
        f.truncate(max(1, f.tell() // 2))
        os.kill(os.getpid(), signal.SIGKILL)


def atomic_save(obj, path: Path) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            torch.save(obj, f)
            if _FAULT:
                _maybe_die_mid_write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # a failed write (full disk, Ctrl-C) leaves nothing behind
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)  # make the rename itself durable
    finally:
        os.close(dir_fd)


def save_checkpoint(state: dict, run_dir: Path) -> Path:
    run_dir = Path(run_dir)
    current = run_dir / CHECKPOINT
    if current.exists():
        os.replace(current, run_dir / PREVIOUS)
    atomic_save({"mark": _MARK, "state": state}, current)
    return current


def _load(path: Path) -> dict:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # a truncated zip, a foreign file, ...
        raise CheckpointError(f"checkpoint {path} is unreadable ({type(exc).__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("mark") != _MARK:
        raise CheckpointError(f"checkpoint {path} is not a boxpush checkpoint")
    return payload["state"]


def load_checkpoint(run_dir: Path, warn=print) -> dict | None:
    """The newest readable checkpoint in ``run_dir``, or None if there is none at all."""
    run_dir = Path(run_dir)
    candidates = [p for p in (run_dir / CHECKPOINT, run_dir / PREVIOUS) if p.exists()]
    errors = []
    for path in candidates:
        try:
            state = _load(path)
        except CheckpointError as exc:
            errors.append(str(exc))
            warn(f"warning: {exc}; trying the previous checkpoint")
            continue
        return state
    if errors:
        raise CheckpointError("; ".join(errors) + " — no usable checkpoint is left; delete the run folder to restart")
    return None


def load_final(path: Path) -> dict:
    """A run's ``final_networks.pt`` (or the run folder holding it), checked for format."""
    path = Path(path)
    if path.is_dir():
        path = path / FINAL
    if not path.exists():
        raise FileNotFoundError(f"no trained networks at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise CheckpointError(f"{path} is unreadable ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict) or data.get("format") != FINAL_FORMAT:
        raise CheckpointError(f"{path} is not a boxpush final-networks file")
    return data
