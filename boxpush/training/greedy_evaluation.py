"""Greedy test episodes of a trainer's networks: the periodic evaluation and the final score."""

from __future__ import annotations

from dataclasses import replace

import torch

from ..env import BoxPushEnv, EnvConfig, RewardConfig
from ..env.episodes import run_episodes
from ..env.task import TaskConfig
from ..learners.greedy import greedy_actions
from ..learners.qnet import StackedDuelingQNet


def evaluate_greedy(
    qnet: StackedDuelingQNet,
    env_cfg: EnvConfig,
    reward: RewardConfig,
    episodes: int,
    seed: int,
    noise: float = 0.0,
    task: TaskConfig | str = "t",
) -> dict[str, torch.Tensor]:
    """``episodes`` greedy test episodes of each replica of ``qnet`` (group ``[R, n]``), all at once.

    The test worlds are seeded by ``seed`` alone, so every replica meets the same start poses. Returns
    per-replica ``score``, ``success`` and ``length`` means ``[R]``.
    """
    R = qnet.group_shape[0]
    # the team reward's return and the score do not depend on the credit: no counterfactual worlds needed
    reward = replace(reward, credit="shared")
    env = BoxPushEnv(env_cfg, reward, batch_size=R * episodes, seed=seed, pose_repeat=R, task=task)
    gen = torch.Generator().manual_seed(seed)
    res = run_episodes(env, lambda td: greedy_actions(qnet, td["agents", "observation"]), 1, noise, gen)
    replica = res["world"] % R
    out = {}
    for key in ("score", "success", "length", "return"):
        total = torch.zeros(R, dtype=torch.float64).index_add_(0, replica, res[key].double())
        out[key] = total / episodes
    return out
