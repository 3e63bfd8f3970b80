"""``algo.update=auto``: the faster of the native and the fused update on this machine, timed once.

Which one is faster depends on the CPU (the kernel's vector width, the matrix library's kernels, the
divider), so no fixed rule holds on every machine. The first time a shape (networks, batch, layer sizes,
threads) meets a machine, both updates are timed on synthetic data for at most about a second, interleaved,
and the faster one's name is cached beside the built kernel (``<kernel>.auto.json``); every later run of that
shape on that machine reads the cache. The timing draws from its own generator and leaves the global RNG as
it was, so a run's numbers do not depend on whether the cache was there. Where the kernel cannot be built,
``auto`` is ``fused`` and says why.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

import torch

from ..env.geometry import N_ACTIONS
from . import native
from .schema import IQLConfig

TIMED_NETWORKS = 128  # at most this many networks are timed: the per-network cost is flat beyond it
BUDGET_S = 0.8  # timed rounds stop once both updates together have run this long (after at least MIN_ROUNDS)
MIN_ROUNDS, MAX_ROUNDS = 3, 15


def _shape_key(group_size: int, obs_size: int, hidden, n_actions: int, batch_size: int) -> str:
    G = min(int(group_size), TIMED_NETWORKS)
    return f"G{G}-O{obs_size}-H{'x'.join(map(str, hidden))}-A{n_actions}-B{batch_size}-t{torch.get_num_threads()}"


def _cache_file() -> Path:
    return Path(native._load()[0].path).with_suffix(".auto.json")


def _read_cache() -> dict:
    try:
        data = json.loads(_cache_file().read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _write_cache(key: str, entry: dict) -> None:
    path = _cache_file()
    data = {**_read_cache(), key: entry}
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
        tmp.replace(path)  # atomic; two jobs timing at once both write a valid file
    except OSError:
        tmp.unlink(missing_ok=True)  # a read-only cache: the choice is still made, only not remembered


def time_updates(group_size: int, obs_size: int, hidden, n_actions: int, batch_size: int) -> tuple[float, float]:
    """Median seconds of one native and one fused update (forward, backward, Adam) of ``min(group_size,
    TIMED_NETWORKS)`` networks on a fixed synthetic minibatch, in interleaved rounds."""
    from .iql import IQLearners  # (iql.py imports this module)
    from .optim import fused_adam_step

    G = min(int(group_size), TIMED_NETWORKS)
    with torch.random.fork_rng(devices=[]):
        gen = torch.Generator().manual_seed(0)
        cfg = IQLConfig(
            update="fused",
            hidden=list(hidden),
            batch_size=batch_size,
            learning_starts=max(batch_size, 32),
            buffer_size=max(batch_size, 1000),
        )
        learners = IQLearners(cfg, (1, G), obs_size, generator=gen)
        update = native.NativeDQNUpdate(learners.qnet, learners.optimizer)
        x = torch.randn(G, batch_size, obs_size, generator=gen)
        action = torch.randint(0, n_actions, (G, batch_size), generator=gen)
        y = torch.randn(G, batch_size, generator=gen)
        rows = torch.arange(G * batch_size).view(G, batch_size)

        def run_native():
            update(x, rows, action, y)

        def run_fused():
            learners.updater.fused(x, action, y=y)
            fused_adam_step(learners.optimizer)

        times: dict[str, list[float]] = {"native": [], "fused": []}
        for fn in (run_native, run_fused, run_native, run_fused):  # warm-up: first-touch of memory, workspaces
            fn()
        spent = 0.0
        for r in range(MAX_ROUNDS):
            for name, fn in (("native", run_native), ("fused", run_fused)):
                t0 = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t0)
                spent += times[name][-1]
            if r + 1 >= MIN_ROUNDS and spent > BUDGET_S:
                break
    return statistics.median(times["native"]), statistics.median(times["fused"])


def choose(group_size: int, obs_size: int, hidden, n_actions: int, batch_size: int) -> tuple[str, str]:
    """``("native" | "fused", why)``: the faster update for this shape on this machine (timed once, then
    read from the cache), or ``fused`` where the kernel is not available."""
    reason = native.unavailable_reason(hidden, n_actions)
    if reason:
        return "fused", f"the native kernel is not available here: {reason}"
    key = _shape_key(group_size, obs_size, hidden, n_actions, batch_size)
    entry = _read_cache().get(key)
    source = "cached"
    if not (isinstance(entry, dict) and entry.get("choice") in ("native", "fused")):
        native_s, fused_s = time_updates(group_size, obs_size, hidden, n_actions, batch_size)
        entry = {
            "choice": "native" if native_s <= fused_s else "fused",
            "native_ms": round(native_s * 1e3, 3),
            "fused_ms": round(fused_s * 1e3, 3),
        }
        _write_cache(key, entry)
        source = "timed now"
    lib = native._load()[0]
    why = (
        f"{source} on {native.cpu_description()}: native ({lib.isa} build) {entry['native_ms']} ms against fused "
        f"{entry['fused_ms']} ms per update of {min(int(group_size), TIMED_NETWORKS)} networks ({key}; "
        f"cache {_cache_file()})"
    )
    return entry["choice"], why


def resolve(cfg: IQLConfig, group_size: int, obs_size: int, device: str = "cpu") -> tuple[str, str]:
    """The update ``cfg.update`` names for ``group_size`` networks on ``device`` here, and why: ``auto`` is
    the faster of ``native`` and ``fused`` (:func:`choose`) on the CPU and ``fused`` on a GPU (the kernel is
    CPU code), any other name is taken as set."""
    if cfg.update == "auto" and str(device) != "cpu":
        return "fused", f"the learners are on {device}, and the native kernel runs on the CPU only"
    if cfg.update == "auto":
        return choose(group_size, obs_size, cfg.hidden, N_ACTIONS, cfg.batch_size)
    return cfg.update, "set by algo.update"
