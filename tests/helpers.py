"""Shared test helpers (importable because pytest puts tests/ on sys.path: the folder has no __init__.py)."""

import os
import subprocess
import sys
from pathlib import Path

import torch

from boxpush.env import BoxPushEnv
from boxpush.learners.registry import make_learners

ROOT = Path(__file__).resolve().parents[1]  # the repository: where train.py, evaluate.py, plot.py and conf/ are


def run_script(
    script: str, *args, timeout: float = 300, cwd=ROOT, env: dict | None = None
) -> subprocess.CompletedProcess:
    """``python <script> <args>`` as a user runs it from ``cwd`` (``script`` relative to it), output
    captured. ``HYDRA_FULL_ERROR`` is cleared, so that errors are boxpush's one line, not Hydra's traceback."""
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", **(env or {})}
    return subprocess.run(
        [sys.executable, str(script), *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def filled_learners(cfg, group_shape, obs_size, steps=60, seed=0):
    """Learners of ``cfg``'s algorithm for ``group_shape = (S, n)`` after ``steps`` env steps of ε-greedy play
    stored in their memory (seeded: the same call gives the same learners)."""
    torch.manual_seed(seed)
    S, n = group_shape
    env = BoxPushEnv(batch_size=S, n_agents=n, seed=seed)
    learners = make_learners(cfg, (S, n), obs_size)
    td = env.reset()
    for _ in range(steps):
        learners.act(td)
        out, td = env.step_and_maybe_reset(td)
        learners.observe(out)
    return learners
