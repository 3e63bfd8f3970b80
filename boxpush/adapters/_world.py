"""One box-pushing world driven one step at a time: the part both adapters share.

:class:`OneWorld` wraps a :class:`~boxpush.env.BoxPushEnv` with ``batch_size=1`` and speaks numpy and
Python scalars instead of tensordicts. Everything the world does (physics, sensing, rewards, episode
ends, start jitter, rendering) is the TorchRL env's own code; this class only translates, keeps the
episode's state (ended or not, the last actions for drawing) and applies the seeding convention of
Gymnasium and PettingZoo. It imports neither library, so it can be tested and reused without them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from boxpush.env import BoxPushEnv


@dataclass
class Transition:
    """What one step of the world returns, already as numpy arrays and Python scalars."""

    observations: np.ndarray  # [n, obs] float32: row i is agent i's observation (the same shared state)
    rewards: np.ndarray  # [n] float32: each agent's reward (the shared R_tot repeated, or its difference reward)
    terminated: bool  # the box touched the target, or a wall with on_wall="end"
    truncated: bool  # max_steps reached without terminating
    info: dict  # every reward term, the score, success and wall flags of this step, the box's angular speed


class OneWorld:
    """A single world of :class:`BoxPushEnv`, stepped with ``n`` integer actions at a time.

    ``options`` are :class:`BoxPushEnv`'s keyword arguments (``n_agents``, ``reward``, ``task``, any
    :class:`~boxpush.env.EnvConfig` field such as ``on_wall`` or ``max_steps``), validated by it.
    ``batch_size`` is fixed to 1: several worlds are what the TorchRL env itself is for.

    Seeding follows Gymnasium and PettingZoo: ``reset(seed=s)`` makes the episodes that follow a function
    of ``s`` (the same starts as ``BoxPushEnv(seed=s)``), ``reset()`` continues the current stream, and a
    first ``reset()`` without a seed seeds from the operating system's entropy.
    """

    def __init__(self, **options):
        if "batch_size" in options:
            raise TypeError("the adapters drive exactly one world; for batched worlds use boxpush.env.BoxPushEnv")
        if "seed" in options:
            raise TypeError("seed the adapters through reset(seed=...), as their libraries do")
        self.env = BoxPushEnv(batch_size=1, **options)
        self.n_agents = self.env.n_agents
        self._seeded = False
        self._ended = True  # no episode until the first reset
        self._last_actions: np.ndarray | None = None

    # ---------------------------------------------------------------- specs of one agent
    def agent_observation_spec(self, agent: int):
        """The TorchRL spec of agent ``agent``'s observation: the env's ``("agents", "observation")`` row."""
        return self.env.observation_spec["agents", "observation"][0, agent]

    def agent_action_spec(self, agent: int):
        """The TorchRL spec of agent ``agent``'s action: the env's ``("agents", "action")`` entry."""
        return self.env.action_spec["agents", "action"][0, agent]

    # ---------------------------------------------------------------- episodes
    @property
    def episode_ended(self) -> bool:
        """True before the first reset and after a step that terminated or truncated the episode."""
        return self._ended

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start an episode; returns the observations ``[n, obs]`` (float32, a fresh array)."""
        if seed is None and not self._seeded:
            seed = int(np.random.SeedSequence().entropy % 2**63)
        if seed is not None:
            self.env.set_seed(int(seed))
            self._seeded = True
        td = self.env.reset()
        self._ended = False
        self._last_actions = None
        return td["agents", "observation"][0].numpy().copy()

    def step(self, actions) -> Transition:
        """Advance the world one step with ``actions`` (``n`` integers in 0..5, one per agent).

        Raises ``RuntimeError`` once the episode has ended (reset first) and ``ValueError`` for actions of
        the wrong count or outside 0..5 (the env's own check).
        """
        if self._ended:
            raise RuntimeError("the episode has ended (or never started): call reset() first")
        a = torch.as_tensor(np.asarray(actions))
        if a.numel() != self.n_agents:
            raise ValueError(f"expected {self.n_agents} actions, got {a.numel()}")
        a = a.reshape(1, self.n_agents)
        td = TensorDict({"agents": TensorDict({"action": a}, batch_size=(1, self.n_agents))}, batch_size=(1,))
        nxt = self.env.step(td)["next"]
        terminated = bool(nxt["terminated"].item())
        truncated = bool(nxt["truncated"].item())
        self._ended = terminated or truncated
        self._last_actions = a[0].numpy().copy()
        info = {}
        for key, value in nxt["info"].items():
            info[key] = bool(value.item()) if value.dtype == torch.bool else float(value.item())
        return Transition(
            observations=nxt["agents", "observation"][0].numpy().copy(),
            rewards=nxt["agents", "reward"][0, :, 0].numpy().copy(),
            terminated=terminated,
            truncated=truncated,
            info=info,
        )

    def render(self, size: int = 400) -> np.ndarray:
        """RGB frame ``[size, size, 3]`` uint8 of the world, the agents drawn where they last pushed."""
        return self.env.render(0, actions=self._last_actions, size=size)

    def close(self) -> None:
        self.env.close()
