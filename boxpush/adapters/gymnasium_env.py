"""One agent pushing the box, as a Gymnasium env (``pip install -e ".[gymnasium]"``).

Importing this module registers ``"boxpush/BoxPush-v0"``::

    import gymnasium
    import boxpush.adapters.gymnasium_env  # registers boxpush/BoxPush-v0
    env = gymnasium.make("boxpush/BoxPush-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

or without the import, Gymnasium's ``"module:id"`` form:
``gymnasium.make("boxpush.adapters.gymnasium_env:boxpush/BoxPush-v0")``; or construct
:class:`BoxPushGymEnv` directly.

The world is :class:`~boxpush.env.BoxPushEnv` with ``n_agents=1`` and ``batch_size=1``: the observation
space is its ``("agents", "observation")`` spec for the one agent (``Box(-inf, inf, (76,), float32)`` by
default), the action space its ``("agents", "action")`` spec (``Discrete(6)``: the push region). The
episode terminates when the box touches the target (or a wall, with ``on_wall="end"``) and is truncated by
the env's own ``max_steps`` (so the registration adds no ``TimeLimit``). ``info`` after a step holds every
reward term, ``total``, ``score``, ``success``, ``wall`` and the box's ``angular_speed`` (rad/s); after a
reset it is empty. Seeding: as for
the PettingZoo adapter (``reset(seed=s)`` gives ``BoxPushEnv(seed=s)``'s starts). Teams of several agents
are the PettingZoo adapter's job (:mod:`boxpush.adapters.pettingzoo_env`).
"""

from __future__ import annotations

import gymnasium
import numpy as np

from ._spaces import spec_to_space
from ._world import OneWorld

ENV_ID = "boxpush/BoxPush-v0"


class BoxPushGymEnv(gymnasium.Env):
    """One agent, one world. ``options`` are :class:`BoxPushEnv`'s keywords except ``n_agents`` (fixed to 1)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # plot.py's video speed, as in the PettingZoo adapter

    def __init__(self, render_mode: str | None = None, render_size: int = 400, **options):
        if "n_agents" in options and options["n_agents"] != 1:
            raise ValueError(
                f"the Gymnasium view has exactly one agent (got n_agents={options['n_agents']}); "
                "teams are boxpush.adapters.pettingzoo_env.parallel_env"
            )
        options["n_agents"] = 1
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = render_size
        self._world = OneWorld(**options)
        self.observation_space = spec_to_space(self._world.agent_observation_spec(0))
        self.action_space = spec_to_space(self._world.agent_action_spec(0))

    @property
    def world(self):
        """The underlying :class:`~boxpush.env.BoxPushEnv` (one world, one agent)."""
        return self._world.env

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``(observation, {})``. ``options`` are accepted and ignored (none defined)."""
        super().reset(seed=seed)  # seeds self.np_random as Gymnasium expects; the world's starts use ``seed``
        obs = self._world.reset(seed)
        return obs[0], {}

    def step(self, action):
        """Push from region ``action`` (0..5): ``(observation, reward, terminated, truncated, info)``."""
        t = self._world.step([action])
        return t.observations[0], float(t.rewards[0]), t.terminated, t.truncated, t.info

    def render(self) -> np.ndarray | None:
        """An RGB frame ``[render_size, render_size, 3]`` uint8 in ``rgb_array`` mode; None (with a warning) without a mode."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self._world.render(self.render_size)

    def close(self) -> None:
        self._world.close()


if ENV_ID not in gymnasium.registry:  # re-importing (e.g. importlib.reload) must not warn about re-registering
    gymnasium.register(id=ENV_ID, entry_point=f"{__name__}:BoxPushGymEnv", max_episode_steps=None)
