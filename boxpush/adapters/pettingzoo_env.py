"""The box-pushing world as a PettingZoo environment (``pip install -e ".[pettingzoo]"``).

``parallel_env(n_agents=4, **options)`` gives a :class:`pettingzoo.ParallelEnv` over one world of
:class:`~boxpush.env.BoxPushEnv`; ``env(...)`` gives the same world in PettingZoo's AEC (turn-by-turn)
form, made by PettingZoo's own ``parallel_to_aec`` conversion::

    from boxpush.adapters.pettingzoo_env import parallel_env
    env = parallel_env(n_agents=4, render_mode="rgb_array")
    obs, infos = env.reset(seed=0)
    while env.agents:
        obs, rewards, terminations, truncations, infos = env.step(
            {a: env.action_space(a).sample() for a in env.agents})
    frame = env.render()   # [400, 400, 3] uint8

What PettingZoo sees:

* agents ``"agent_0"`` … ``"agent_{n-1}"``, all present for the whole episode and removed together when
  it ends (the box touches the target or, with ``on_wall="end"``, a wall: ``terminations``; ``max_steps``
  reached: ``truncations``). Stepping after that raises until ``reset``.
* each agent's observation space is the TorchRL env's ``("agents", "observation")`` spec of one agent
  (``Box(-inf, inf, (76,), float32)`` by default) and its action space the ``("agents", "action")`` spec
  (``Discrete(6)``: the push region). Every agent sees the same state; its reward is the team's R_tot, or
  its own difference reward with ``reward="difference"`` (``rewards`` then differ between agents).
* ``infos[agent]`` after a step: every reward term (``rewards.TERMS``: the paper's four and the two shaping terms),
  their sum ``total``, the 0–100 ``score``, the ``success`` and ``wall`` flags of that step and the box's
  ``angular_speed`` (|ω|, rad/s) after it; ``{}`` after a reset.
* ``state()`` is the shared state (the observation every agent sees), ``state_space`` its space.
* ``reset(seed=s)`` gives the starts of ``BoxPushEnv(seed=s)``; ``reset()`` continues; the first
  ``reset()`` without a seed seeds from OS entropy. ``options`` are accepted and ignored (none defined).
* ``render()`` with ``render_mode="rgb_array"`` is :meth:`BoxPushEnv.render`: the world with each agent
  drawn at the region it pushed in the last step. No ``"human"`` mode (no window).

World options are :class:`BoxPushEnv`'s keywords: ``reward`` (a preset name or a ``RewardConfig``) and any
:class:`~boxpush.env.EnvConfig` field, validated by it. Left out, they are ``EnvConfig``'s defaults, the
world ``train.py`` trains on (``conf/env/default.yaml``). Not supported: batched worlds (use the TorchRL env),
``seed=`` in the constructor (seed through ``reset``).
"""

from __future__ import annotations

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from ._spaces import spec_to_space
from ._world import OneWorld

RENDER_MODES = ["rgb_array"]


class BoxPushParallelEnv(ParallelEnv):
    """One box-pushing world as a PettingZoo ``ParallelEnv``; see the module docstring for the contract."""

    # render_fps: a step is 1 s of world time; 4 frames/s is the playback speed of plot.py's videos
    metadata = {"name": "boxpush_v0", "render_modes": RENDER_MODES, "render_fps": 4, "is_parallelizable": True}

    def __init__(self, n_agents: int | None = None, render_mode: str | None = None, render_size: int = 400, **options):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = render_size
        if n_agents is not None:  # None: EnvConfig's default team size
            options["n_agents"] = n_agents
        self._world = OneWorld(**options)
        self.possible_agents = [f"agent_{i}" for i in range(self._world.n_agents)]
        self.agents: list[str] = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        # built once: PettingZoo requires the same space object on every call (seeding a space must stick)
        self.observation_spaces = {
            a: spec_to_space(self._world.agent_observation_spec(i)) for a, i in self._index.items()
        }
        self.action_spaces = {a: spec_to_space(self._world.agent_action_spec(i)) for a, i in self._index.items()}
        self.state_space = spec_to_space(self._world.agent_observation_spec(0))
        self._state: np.ndarray | None = None

    @property
    def world(self):
        """The underlying :class:`~boxpush.env.BoxPushEnv` (one world), e.g. for its config or physics."""
        return self._world.env

    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Space:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``(observations, infos)``, keyed by agent (infos empty)."""
        obs = self._world.reset(seed)
        self.agents = self.possible_agents[:]
        self._state = obs[0]
        return {a: obs[i] for a, i in self._index.items()}, {a: {} for a in self.agents}

    def step(self, actions: dict):
        """One step with an action for every live agent.

        Returns ``(observations, rewards, terminations, truncations, infos)``, each keyed by the agents that
        acted; when the episode ends, ``self.agents`` becomes empty.
        """
        if not self.agents:
            raise RuntimeError("no live agents: the episode has ended (or never started); call reset()")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self._index]
        if missing or unknown:
            raise ValueError(f"step needs one action per live agent; missing {missing}, unknown {unknown}")
        t = self._world.step([actions[a] for a in self.possible_agents])
        self._state = t.observations[0]
        agents = self.agents
        out = (
            {a: t.observations[self._index[a]] for a in agents},
            {a: float(t.rewards[self._index[a]]) for a in agents},
            {a: t.terminated for a in agents},
            {a: t.truncated for a in agents},
            {a: dict(t.info) for a in agents},  # one dict each: a caller editing one agent's info must not edit all
        )
        if t.terminated or t.truncated:
            self.agents = []
        return out

    def state(self) -> np.ndarray:
        """The shared state every agent observes (a copy), as of the last reset or step."""
        if self._state is None:
            raise RuntimeError("no state before the first reset()")
        return self._state.copy()

    def render(self) -> np.ndarray | None:
        """An RGB frame ``[render_size, render_size, 3]`` uint8 in ``rgb_array`` mode; None (with a warning) without a mode."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' to the constructor"
            )
            return None
        return self._world.render(self.render_size)

    def close(self) -> None:
        self._world.close()


def parallel_env(n_agents: int | None = None, render_mode: str | None = None, **options) -> BoxPushParallelEnv:
    """A PettingZoo ``ParallelEnv`` over one world of ``n_agents`` agents (default: ``EnvConfig``'s team size).

    ``options``: ``render_size`` (frame side in pixels, 400) and :class:`BoxPushEnv`'s keywords.
    """
    return BoxPushParallelEnv(n_agents=n_agents, render_mode=render_mode, **options)


def env(n_agents: int | None = None, render_mode: str | None = None, **options):
    """The same world as a PettingZoo AEC env, converted by PettingZoo's ``parallel_to_aec`` (unchanged)."""
    return parallel_to_aec(parallel_env(n_agents=n_agents, render_mode=render_mode, **options))
