"""Run whole episodes in every world of a batched env: for tests, evaluation and baselines."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase

from .boxpush_env import BoxPushEnv


def run_episodes(
    env: BoxPushEnv,
    policy: Callable[[TensorDictBase], torch.Tensor],
    episodes_per_world: int = 1,
    noise: float | torch.Tensor = 0.0,
    generator: torch.Generator | None = None,
    trajectory: bool = False,
) -> dict[str, torch.Tensor]:
    """Step every world until each has finished ``episodes_per_world`` episodes.

    ``policy(td) -> actions [B, n]`` sees the current env tensordict. With ``noise = p``, each agent's action
    is replaced by a uniformly random one with probability p at every step (drawn from ``generator``); a
    tensor ``[B]`` gives each world its own p.
    Returns per-episode ``world``, ``score``, ``success``, ``wall``, ``length``, ``return`` and
    ``angular_speed`` (the box's mean |ω| over the episode's steps, rad/s, as episodes.csv has it) (flat
    tensors, in order of finishing); with ``trajectory=True`` also ``poses [T, B, 3]`` and ``actions [T, B, n]``.
    Worlds that are done keep stepping (and their further episodes are ignored): the batch stays whole.
    """
    B, n = env.batch_size[0], env.n_agents
    p = torch.as_tensor(noise, dtype=torch.float32).expand(B)[:, None]  # [B, 1]
    noisy = bool((p > 0).any())
    td = env.reset()
    finished = torch.zeros(B, dtype=torch.int64)
    ret = torch.zeros(B, dtype=torch.float64)
    spin = torch.zeros(B, dtype=torch.float64)  # the sum of the box's |ω| over the episode's steps
    out = {k: [] for k in ("world", "score", "success", "wall", "length", "return", "angular_speed")}
    poses, acts = [], []
    while bool((finished < episodes_per_world).any()):
        actions = policy(td)
        if noisy:
            flip = torch.rand(B, n, generator=generator) < p
            actions = torch.where(flip, torch.randint(0, 6, (B, n), generator=generator), actions)
        if trajectory:
            poses.append(
                torch.cat(
                    [torch.from_numpy(env.physics.position), torch.from_numpy(env.physics.angle)[:, None]], -1
                ).clone()
            )
            acts.append(actions.clone())
        td.set(("agents", "action"), actions)
        steps_before = env.steps.clone()
        step, td = env.step_and_maybe_reset(td)
        nxt = step["next"]
        ret += nxt["info", "total"].squeeze(-1).double()
        spin += nxt["info", "angular_speed"].reshape(B).double()
        done = nxt["done"].squeeze(-1)
        keep = done & (finished < episodes_per_world)
        out["world"].append(keep.nonzero().squeeze(-1))
        for key in ("score", "success", "wall"):
            out[key].append(nxt["info", key].squeeze(-1)[keep])
        out["length"].append(steps_before[keep] + 1)
        out["return"].append(ret[keep].clone())
        out["angular_speed"].append(spin[keep] / (steps_before[keep] + 1))
        ret[done], spin[done] = 0, 0
        finished += done.long()
        if hasattr(policy, "episode_done"):
            policy.episode_done(done)
    result = {k: torch.cat(v) for k, v in out.items()}
    if trajectory:
        result["poses"], result["actions"] = torch.stack(poses), torch.stack(acts)
    return result
