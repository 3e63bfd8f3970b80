"""Counterfactual worlds for difference rewards (``reward.credit=difference``).

Agent i's difference reward is D_i = R − R₋ᵢ (Wolpert & Tumer 2002): the team reward of the step minus the
team reward the same step would have given had agent i not pushed. R₋ᵢ comes from stepping the world again
from the same state with the other n − 1 agents' pushes only, through the same physics, so it is exact: no
model of the box's motion is involved, and contacts (walls, obstacles, the target) count as they would have.

n copies of the env's B worlds, one ``PhysicsWorlds`` per agent index: copy i holds, for every world, the
world in which agent i held back. Each copy has the env's own layout (the same offsets in its own space), so
a box state copies over exactly, coordinates and all, and a copy steps as the real world would (tested
against a team without that agent: tests/test_rewards.py). Per env step: every copy's boxes are set to the
real boxes' pre-step state (four chipmunk setters per box), pushed, and stepped; the cost is about n times
the real world's physics (docs/rewards.md has the measured env-steps/s).

Exactness needs the copied box to carry no hidden contact state (a bias velocity from the last push-out, the
space's pairs and cached contacts): ``PhysicsWorlds.step`` starts every step without it, for the real box and
the copies alike, so a copy set to the real box's state steps as the real box would.
"""

from __future__ import annotations

import numpy as np
from pymunk._chipmunk import lib as _cp

from .physics import PhysicsWorlds
from .schema import EnvConfig
from .task import TaskConfig


class Counterfactuals:
    """The n "agent i held back" copies of B worlds."""

    def __init__(self, cfg: EnvConfig, task: TaskConfig, batch: int, n_agents: int):
        self.n = n_agents
        self.copies = [PhysicsWorlds(cfg, task, batch) for _ in range(n_agents)]
        # the other agents of each agent: others[i] = (0, …, i−1, i+1, …, n−1), in order (the sums below add
        # in the order a team without agent i adds its pushes)
        self.others = np.array([[j for j in range(n_agents) if j != i] for i in range(n_agents)], dtype=np.int64)

    def set_target(self, index: np.ndarray, position: np.ndarray, angle: np.ndarray) -> None:
        for copy in self.copies:
            copy.set_target(index, position, angle)

    def step(self, real: PhysicsWorlds, action: np.ndarray, dv_table: np.ndarray, dw_table: np.ndarray):
        """Step every copy from ``real``'s current (pre-step) box states with the pushes ``action [B, n]``
        minus agent i's; returns positions ``[n, B, 2]``, angles ``[n, B]`` and the wall and target contacts
        ``[n, B]`` of the copies after the step."""
        n, B = self.n, real.batch
        others = action[:, self.others]  # [B, n, n − 1]
        dv, dw = dv_table[others].sum(2), dw_table[others].sum(2)  # [B, n, 2], [B, n]
        state = real.raw_state()  # [B, 6]: x, y (shared space), angle, vx, vy, ω, as pymunk holds them
        xy, angle = state[:, :2].tolist(), state[:, 2].tolist()
        set_p, set_a = _cp.cpBodySetPosition, _cp.cpBodySetAngle
        pos = np.empty((n, B, 2))
        ang = np.empty((n, B))
        wall = np.empty((n, B), dtype=bool)
        target = np.empty((n, B), dtype=bool)
        for i, copy in enumerate(self.copies):  # n spaces; the boxes of each are set in one pass over B worlds
            for ptr, p, a in zip(copy._ptrs, xy, angle):
                set_a(ptr, a)
                set_p(ptr, p)
            # PhysicsWorlds.step sets each box's velocity from these (the real boxes' as read) plus the pushes
            copy.velocity[:], copy.angle[:], copy.angular_velocity[:] = real.velocity, real.angle, real.angular_velocity
            copy.step(dv[:, i], dw[:, i])
            pos[i], ang[i] = copy.position, copy.angle
            wall[i], target[i] = copy.wall_contact, copy.target_contact
        return pos, ang, wall, target
