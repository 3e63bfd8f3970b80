"""A scripted team that solves the task with privileged pose information: the solvability baseline.

Each step the team asks for a change of the box's velocity and spin that steers it to each world's goal pose:
turn the box to the goal angle while sliding onto the goal face's normal line 80 px short of contact, then
push straight into the face. It knows no obstacles.
Agents then pick, one after another, the push that brings the team's summed effect closest to the request
(pushes that cancel are allowed, so a large team can still make small moves). It is a yardstick for the
environment (is the task solvable? what does a good trajectory look like?), not a learner.
"""

from __future__ import annotations

import math

import torch

from . import geometry
from .boxpush_env import BoxPushEnv
from .task import FACES, cos_sin_deg


class ScriptedTeam:
    def __init__(self, env: BoxPushEnv, max_speed: float = 25.0, gain: float = 0.15, turn_gain: float = 0.3):
        task = env.task
        self.env = env
        self.max_speed, self.gain, self.turn_gain = max_speed, gain, turn_gain
        (px, py), self.goal_angle = task.goal_pose()
        self.goal = torch.tensor([px, py], dtype=torch.float64)
        nx, ny = FACES[task.goal.face]
        c, s = cos_sin_deg(task.target.angle_deg)
        into_face = torch.tensor([-(c * nx - s * ny), -(s * nx + c * ny)], dtype=torch.float64)
        self.staging = self.goal - 80.0 * into_face  # on the face's normal line, 80 px short of contact
        self.push_dir = into_face
        self.dv, self.dw = env._dv_table, env._dw_table

    def _follow_the_target(self) -> None:
        """A moving target: each world's goal, staging point and push direction from its target's pose."""
        goal, goal_angle = self.env.goal_poses()
        self.goal, self.goal_angle = torch.from_numpy(goal), torch.from_numpy(goal_angle)
        nx, ny = FACES[self.env.task.goal.face]
        ta = torch.from_numpy(self.env.targets[1])
        c, s = torch.cos(ta), torch.sin(ta)
        self.push_dir = -torch.stack([c * nx - s * ny, s * nx + c * ny], dim=-1)
        self.staging = self.goal - 80.0 * self.push_dir

    def __call__(self, td=None) -> torch.Tensor:
        """Actions ``[B, n]`` for the env's current state."""
        if self.env.targets is not None:
            self._follow_the_target()
        ph = self.env.physics
        pos = torch.from_numpy(ph.position)
        ang = torch.from_numpy(ph.angle)
        vel = torch.from_numpy(ph.velocity)
        w = torch.from_numpy(ph.angular_velocity)
        # The box is symmetric under a half turn: aim for the nearer of goal_angle and goal_angle + π.
        err = geometry.wrap_angle(2 * (self.goal_angle - ang)) / 2
        aligned = (err.abs() < math.radians(4)) & ((pos - self.staging).norm(dim=-1) < 25)
        self._aligned = getattr(self, "_aligned", torch.zeros_like(aligned)) | aligned
        waypoint = torch.where(self._aligned[:, None], self.goal + 20 * self.push_dir, self.staging)
        v_goal = self.gain * (waypoint - pos)
        speed = v_goal.norm(dim=-1, keepdim=True).clamp(min=1e-9)
        v_goal = v_goal * (self.max_speed / speed).clamp(max=1.0)
        need_v = geometry.rotate(v_goal - vel, -ang)  # in the box frame, like the push table
        need_w = self.turn_gain * err - w
        scale_w = 1.0 / self.dw.abs().max()  # one push's worth of spin weighs like one push's worth of speed
        B, n = pos.shape[0], self.env.n_agents
        actions = torch.zeros(B, n, dtype=torch.int64)
        for k in range(n):  # greedy allocation; a scripted baseline, not a hot path
            cost = ((need_v[:, None] - self.dv[None]) ** 2).sum(-1) + ((need_w[:, None] - self.dw[None]) * scale_w) ** 2
            a = cost.argmin(-1)
            actions[:, k] = a
            need_v = need_v - self.dv[a]
            need_w = need_w - self.dw[a]
        return actions

    def episode_done(self, mask: torch.Tensor) -> None:
        """Forget the phase of the worlds that were reset."""
        if hasattr(self, "_aligned"):
            self._aligned = self._aligned & ~mask
