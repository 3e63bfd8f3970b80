"""Geometry of the box-pushing world: push regions, the angles α and β (the goal pose is the task's: task.py).

Frames. Both boxes have their local x-axis along the 60-px side and their local y-axis along the long side
(pymunk ``create_box((60, L))``), as the paper's text implies: a push on a short side moves the box along
its y-axis (see ``push_regions``). Angles are radians, counter-clockwise.

* α: angle from the moving box's x-axis to the target vector (moving-box centre → target centre).
  ``|sin α| = 1`` when the box's long axis points at the target: the stem of the T.
* β: angle from the target box's x-axis to the vector target centre → moving-box centre.
  ``|cos β| = 1`` when the moving box lies on the line through the middle of the target's long side.

Push regions (paper Fig. 2b; the split and the numbering the paper leaves open: docs/choices.md). Each long side is split into two 75-px regions
centred ±37.5 px from the box centre; each short side is one region. An agent's push is an impulse into the
box at its region's centre, so a long-side push turns the box by J·r/I = 37.5/2175 rad/s ≈ 0.99 °/s and a
short-side push only translates it.

All functions are pure and vectorized: arrays carry a leading batch shape ``[...]``. The per-step state
math (α, β) takes float64 numpy arrays: the env computes it every step on ``[B]`` arrays,
where numpy's per-call overhead is a fraction of torch's; the rest (push tables, corners) is torch.
"""

from __future__ import annotations

import math

import numpy as np
import torch

N_ACTIONS = 6


def push_regions(box_width: float, box_length: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Local application points ``[6, 2]`` and unit directions ``[6, 2]`` of the six pushes.

    Region 1 is the +y short side (the push moves the box "downwards along the box's y-axis", paper text),
    then clockwise: 2 (+x, +L/4), 3 (+x, −L/4), 4 (−y), 5 (−x, −L/4), 6 (−x, +L/4).
    """
    hw, hl, q = box_width / 2, box_length / 2, box_length / 4
    points = torch.tensor([[0.0, hl], [hw, q], [hw, -q], [0.0, -hl], [-hw, -q], [-hw, q]], dtype=torch.float64)
    directions = torch.tensor(
        [[0.0, -1.0], [-1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 0.0]], dtype=torch.float64
    )
    return points, directions


def push_effect_tables(
    box_width: float, box_length: float, impulse: float, mass: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-action local velocity change ``[6, 2]`` (px/s) and angular velocity change ``[6]`` (rad/s).

    A rigid body hit by several impulses at one instant changes velocity by the sum of their effects, so a
    team's push is the sum of these rows over its agents: no loop over agents.
    """
    points, directions = push_regions(box_width, box_length)
    inertia = box_moment(mass, box_width, box_length)
    j = impulse * directions
    dv_local = j / mass
    torque = points[:, 0] * j[:, 1] - points[:, 1] * j[:, 0]
    return dv_local, torque / inertia


def box_moment(mass: float, width: float, length: float) -> float:
    """Moment of inertia of a solid rectangle about its centre (pymunk's ``moment_for_box``)."""
    return mass * (width**2 + length**2) / 12.0


def rotate(v: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotate vectors ``[..., 2]`` by ``angle [...]`` (radians, counter-clockwise)."""
    c, s = torch.cos(angle), torch.sin(angle)
    return torch.stack((c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]), dim=-1)


def wrap_angle(a):
    """Wrap to (−π, π] (a torch tensor or a numpy array: both take Python's ``%``)."""
    return math.pi - (math.pi - a) % (2 * math.pi)


def alpha(box_pos: np.ndarray, box_angle: np.ndarray, target_pos: np.ndarray) -> np.ndarray:
    """α in (−π, π]: the target vector's angle in the moving box's frame (``[..., 2]``, ``[...]`` → ``[...]``;
    the target ``[2]``, or ``[..., 2]`` for one per box)."""
    dx, dy = target_pos[..., 0] - box_pos[..., 0], target_pos[..., 1] - box_pos[..., 1]
    c, s = np.cos(box_angle), np.sin(box_angle)
    return np.arctan2(c * dy - s * dx, c * dx + s * dy)  # the target vector rotated by −angle


def beta(box_pos: np.ndarray, target_pos: np.ndarray, target_angle: float) -> np.ndarray:
    """β in (−π, π]: the moving box centre's angle in the target box's frame."""
    return wrap_angle(
        np.arctan2(box_pos[..., 1] - target_pos[..., 1], box_pos[..., 0] - target_pos[..., 0]) - target_angle
    )


def box_corners(pos: torch.Tensor, angle: torch.Tensor, width: float, length: float) -> torch.Tensor:
    """World corners ``[..., 4, 2]`` of rectangles of the given size at ``pos [..., 2]``, ``angle [...]``."""
    hw, hl = width / 2, length / 2
    local = torch.tensor([[-hw, -hl], [hw, -hl], [hw, hl], [-hw, hl]], dtype=pos.dtype)
    return pos.unsqueeze(-2) + rotate(local, angle.unsqueeze(-1))
