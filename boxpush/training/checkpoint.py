"""Atomic checkpoints, the final-networks file, and the lock that keeps one process per run folder.

A checkpoint is written in full to a temporary file in the same folder and flushed to disk; only then is the
current ``checkpoint.pt`` kept as ``checkpoint.prev.pt`` and the new file renamed over it (``os.replace`` is
atomic). A write that fails (full disk, a signal, a crash) therefore changes neither file. The current file
is only rotated into ``checkpoint.prev.pt`` when it is known to be readable, so an unreadable newest file can
never push out the last good one. Loading verifies a completion marker, falls back to the previous file
with a message naming the bad one, and says which file it used.

Every file a run loads (checkpoints, ``final_networks.pt``, which are shared between people) is read with
``torch.load(weights_only=True)``: tensors, plain containers and numbers only, never code. The numpy arrays
of the worlds' physics state are stored as tensors for that reason (:func:`_encode`); checkpoints written
before that hold numpy arrays, which are admitted by an allowlist of numpy's array constructors only.
"""

from __future__ import annotations

import copy
import errno
import fcntl
import os
import re
import signal
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from ..env.schema import recorded_env
from ..errors import BoxpushError

CHECKPOINT = "checkpoint.pt"
PREVIOUS = "checkpoint.prev.pt"
FINAL = "final_networks.pt"
FINAL_FORMAT = "boxpush.final_networks/1"
LOCK = ".lock"
# The checkpoint layout of this release. A checkpoint of another (an earlier release, whose state this code
# does not convert) is refused with one line: resume it with the release that wrote it.
CHECKPOINT_FORMAT = "boxpush.checkpoint/2"
_NUMPY = "__numpy__"  # a numpy array stored as a tensor: {"__numpy__": tensor}


class CheckpointError(BoxpushError, RuntimeError):
    pass


class RunLocked(CheckpointError):
    pass


class OtherRelease(CheckpointError):
    """A checkpoint of another boxpush release: refused, never converted."""


# Fault injection for the reliability tests: BOXPUSH_FAULT=kill-in-save:K makes the K-th checkpoint write of
# this process SIGKILL itself half way through writing its temporary file; enospc-in-save:K makes the K-th
# write fail half way as a full disk does.
_FAULT = os.environ.get("BOXPUSH_FAULT", "")
_saves = 0


class _Writer:
    """A file wrapper that keeps the OSError of a failed write: torch.save reports it only as
    'unexpected pos', which would hide a full disk."""

    def __init__(self, f, fail_after: int | None = None):
        self.f, self.error, self.fail_after, self.written = f, None, fail_after, 0

    def write(self, data) -> int:
        try:
            if self.fail_after is not None and self.written + len(data) > self.fail_after:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            n = self.f.write(data)
        except OSError as exc:
            self.error = exc
            raise
        self.written += n
        return n

    def flush(self) -> None:
        self.f.flush()


def _fault() -> str:
    global _saves
    _saves += 1
    kind, _, k = _FAULT.partition(":")
    return kind if k and _saves == int(k) else ""


def no_space(exc: BaseException) -> bool:
    while exc is not None:
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def _write_temporary(obj, path: Path) -> Path:
    """``obj`` written and fsynced to a temporary file beside ``path``; nothing is left behind on failure."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    fault = _fault() if _FAULT else ""
    try:
        with open(tmp, "wb") as f:
            w = _Writer(f)
            if fault == "enospc-in-save":
                w.fail_after = 4096  # the disk fills up after the first few kB
            try:
                torch.save(obj, w)
            except Exception as exc:
                if w.error is not None:
                    raise w.error from exc
                raise
            if fault == "kill-in-save":
                f.flush()
                f.truncate(max(1, f.tell() // 2))
                os.kill(os.getpid(), signal.SIGKILL)
            f.flush()
            os.fsync(f.fileno())
    except BaseException as exc:
        tmp.unlink(missing_ok=True)  # a failed write (full disk, Ctrl-C) leaves nothing behind
        if no_space(exc):
            raise CheckpointError(
                f"no space left on device while writing {path}; the files already there are "
                "kept; free some space and run the same command again to resume"
            ) from exc
        raise
    return tmp


def _sync_dir(folder: Path) -> None:
    dir_fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(dir_fd)  # make the renames themselves durable
    finally:
        os.close(dir_fd)


def atomic_save(obj, path: Path) -> None:
    path = Path(path)
    tmp = _write_temporary(obj, path)
    os.replace(tmp, path)
    _sync_dir(path.parent)


def _encode(tree):
    """numpy arrays → tensors, so the checkpoint loads with ``weights_only=True``."""
    if isinstance(tree, np.ndarray):
        return {_NUMPY: torch.from_numpy(np.ascontiguousarray(tree).copy())}
    if isinstance(tree, dict):
        changed = {k: e for k, v in tree.items() if (e := _encode(v)) is not v}
        if not changed:
            return tree  # untouched, with its type and attributes (a module state dict's _metadata)
        out = copy.copy(tree)
        out.update(changed)
        return out
    if isinstance(tree, (list, tuple)):
        items = type(tree)(_encode(v) for v in tree)
        return tree if all(a is b for a, b in zip(items, tree)) else items
    return tree


def _decode(tree):
    if isinstance(tree, dict):
        if set(tree) == {_NUMPY}:
            return tree[_NUMPY].numpy()
        for k, v in tree.items():
            tree[k] = _decode(v)
        return tree
    if isinstance(tree, list):
        return [_decode(v) for v in tree]
    if isinstance(tree, tuple):
        return tuple(_decode(v) for v in tree)
    return tree


def save_checkpoint(state: dict, run_dir: Path, current_readable: bool | None = None) -> Path:
    """Write ``state`` as the run's newest checkpoint. The existing ``checkpoint.pt`` becomes
    ``checkpoint.prev.pt`` only if it is readable (``current_readable``; checked by loading when None)."""
    run_dir = Path(run_dir)
    current = run_dir / CHECKPOINT
    tmp = _write_temporary({"mark": CHECKPOINT_FORMAT, "state": _encode(state)}, current)
    try:
        if current.exists():
            if current_readable is None:
                try:
                    _load(current)
                    current_readable = True
                except CheckpointError:
                    current_readable = False
            if current_readable:
                os.replace(current, run_dir / PREVIOUS)
        os.replace(tmp, current)  # an unreadable current file is simply replaced; the previous one stays
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _sync_dir(run_dir)
    return current


def _why(exc: BaseException) -> str:
    """One line for a load failure; torch's weights-only message spans a screen."""
    text = str(exc)
    found = re.search(r"Unsupported global: GLOBAL (\S+)", text)
    if found:
        return f"it holds code or objects other than tensors and plain data ({found.group(1)}); refused to run it"
    if re.search(r"Unsupported operand (\S+)", text):
        return "it is not a file written by torch.save"
    first = text.strip().splitlines()[0] if text.strip() else ""
    return f"{type(exc).__name__}: {first.split('. ')[0][:200]}"


def _load(path: Path) -> dict:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated zip, a foreign file, a pickle that would run code ...
        raise CheckpointError(f"checkpoint {path} is unreadable ({_why(exc)})") from exc
    mark = payload.get("mark") if isinstance(payload, dict) else None
    if isinstance(mark, str) and mark.startswith("boxpush.checkpoint/") and mark != CHECKPOINT_FORMAT:
        raise OtherRelease(
            f"checkpoint {path} was written by another boxpush release ({mark}; this one reads "
            f"{CHECKPOINT_FORMAT}); resume it with that release, or start the run in a new folder"
        )
    if mark != CHECKPOINT_FORMAT or not isinstance(payload.get("state"), dict):
        raise CheckpointError(f"checkpoint {path} is not a boxpush checkpoint")
    return _decode(payload["state"])


def find_checkpoint(run_dir: Path, warn=print) -> tuple[dict, Path, bool] | None:
    """(state, the file it came from, whether ``checkpoint.pt`` is readable) of the newest readable
    checkpoint in ``run_dir``, or None if there is none at all."""
    run_dir = Path(run_dir)
    candidates = [p for p in (run_dir / CHECKPOINT, run_dir / PREVIOUS) if p.exists()]
    errors = []
    for path in candidates:
        try:
            state = _load(path)
        except OtherRelease:  # the previous checkpoint is of the same release: no fallback
            raise
        except CheckpointError as exc:
            errors.append(str(exc))
            warn(f"warning: {exc}; trying the previous checkpoint" if path.name == CHECKPOINT else f"warning: {exc}")
            continue
        return state, path, path.name == CHECKPOINT
    if errors:
        raise CheckpointError("; ".join(errors) + " — no usable checkpoint is left; delete the run folder to restart")
    return None


def load_checkpoint(run_dir: Path, warn=print) -> dict | None:
    """The newest readable checkpoint in ``run_dir``, or None if there is none at all."""
    found = find_checkpoint(run_dir, warn)
    return None if found is None else found[0]


def remove_stale_temporaries(run_dir: Path) -> list[Path]:
    """Temporary files of writes that were killed (only safe while holding the run's lock)."""
    stale = [p for pattern in (".*.tmp-*", ".result.json.tmp") for p in Path(run_dir).glob(pattern) if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


class RunLock:
    """An exclusive ``flock`` on ``<run>/.lock``: the kernel drops it when the process ends, however it ends,
    so a killed run never leaves a stale lock."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / LOCK
        self._fd = None
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(self._fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            self._fd = None
            if exc.errno in (errno.EWOULDBLOCK, errno.EACCES, errno.EAGAIN):
                raise RunLocked(
                    f"{Path(run_dir)} is in use by another train.py (pid {holder}); "
                    "wait for it to end or choose another run folder"
                ) from None
            raise
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    def __del__(self) -> None:  # a Trainer dropped without running still frees its folder
        self.release()


_FINAL_KEYS = {
    "params": dict,
    "architecture": dict,
    "n_agents": int,
    "n_seeds": int,
    "obs_layout": dict,
    "env": dict,
    "reward": dict,
    "final_score": torch.Tensor,
}


def load_final(path: Path) -> dict:
    """A run's ``final_networks.pt`` (or the run folder holding it), checked for format."""
    path = Path(path)
    if path.is_dir():
        path = path / FINAL
    if not path.exists():
        raise FileNotFoundError(f"no trained networks at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"{path} is unreadable ({_why(exc)})") from exc
    if not isinstance(data, dict) or data.get("format") != FINAL_FORMAT:
        raise CheckpointError(f"{path} is not a boxpush final-networks file")
    bad = [k for k, t in _FINAL_KEYS.items() if not isinstance(data.get(k), t)]
    if not bad and not all(isinstance(v, torch.Tensor) for v in data["params"].values()):
        bad = ["params"]
    if bad:
        raise CheckpointError(f"{path} is a damaged boxpush final-networks file (missing or wrong: {', '.join(bad)})")
    data["env"], data["obs_layout"] = recorded_env(data["env"]), recorded_env(data["obs_layout"])
    if "task" not in data:
        data["env"], data["task"] = split_task(data["env"])
    return data


# The env keys that held the T's geometry before the task layer (conf/task/), and where each went.
_TASK_KEYS_OF_OLD_ENV = {
    "box_size": "box.size",
    "box_mass": "box.mass",
    "target_size": "target.size",
    "target_position": "target.position",
    "target_angle_deg": "target.angle_deg",
    "start_position": "start.position",
    "start_angle_deg": "start.angle_deg",
    "start_jitter_px": "start.jitter_px",
    "start_jitter_deg": "start.jitter_deg",
}


def split_task(env: dict) -> tuple[dict, dict]:
    """(env, task) of a final-networks file written before the task layer, whose env held the T's bodies:
    the T task with those values (the networks stay usable by evaluate.py and plot.py)."""
    from ..env.task import task_preset

    old = {k: env[k] for k in _TASK_KEYS_OF_OLD_ENV if k in env}
    task = task_preset("t").updated({_TASK_KEYS_OF_OLD_ENV[k]: v for k, v in old.items()})
    return {k: v for k, v in env.items() if k not in old}, asdict(task)
