"""Shared test helpers (importable because pytest puts tests/ on sys.path: the folder has no __init__.py)."""

import torch

from boxpush.env import BoxPushEnv
from boxpush.learners.registry import make_learners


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
