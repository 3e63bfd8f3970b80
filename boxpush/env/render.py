"""RGB frames of one world, rasterized with numpy (no window, no extra dependency).

Colours follow the paper's Fig. 1: brown moving box, grey target, green agents; obstacles are dark like walls. World y points up, so the
image is flipped vertically. Agents are drawn as small squares just outside the region they push from;
several agents in one region stack outwards.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import push_regions
from .schema import EnvConfig
from .task import TaskConfig

BACKGROUND = (245, 242, 232)
WALL = (60, 60, 60)
TARGET = (150, 150, 150)
BOX = (150, 95, 45)
AGENT = (40, 160, 60)
SENSOR = (215, 210, 195)


def _rect_mask(xs, ys, center, angle, half_w, half_h):
    dx, dy = xs - center[0], ys - center[1]
    c, s = math.cos(angle), math.sin(angle)
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    return (np.abs(lx) <= half_w) & (np.abs(ly) <= half_h)


def render_frame(
    cfg: EnvConfig,
    task: TaskConfig,
    box_pos,
    box_angle: float,
    actions=None,
    size: int = 400,
    sensor: bool = True,
    target_pose: tuple | None = None,
) -> np.ndarray:
    """Frame ``[size, size, 3]`` uint8 of a box at ``box_pos`` (px), ``box_angle`` (rad); ``target_pose``
    ((x, y), angle in rad) places a moving target (None: at the task's pose)."""
    scale = size / cfg.arena_size
    coords = (np.arange(size) + 0.5) / scale
    xs, ys = np.meshgrid(coords, coords[::-1])
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:] = BACKGROUND
    if sensor:
        img[(xs - box_pos[0]) ** 2 + (ys - box_pos[1]) ** 2 <= cfg.sensor_range**2] = SENSOR
    (tx, ty), ta = (
        target_pose if target_pose is not None else (task.target.position, math.radians(task.target.angle_deg))
    )
    tw, tl = task.target.size
    img[_rect_mask(xs, ys, (tx, ty), ta, tw / 2, tl / 2)] = TARGET
    for rect in task.obstacles:
        w, l = rect.size
        img[_rect_mask(xs, ys, rect.position, math.radians(rect.angle_deg), w / 2, l / 2)] = WALL
    bw, bl = task.box.size
    img[_rect_mask(xs, ys, box_pos, box_angle, bw / 2, bl / 2)] = BOX
    if actions is not None and len(actions):
        points, dirs = push_regions(bw, bl)
        side = max(12.0, 4.0 / scale)  # at least 4 image pixels wide
        counts = np.zeros(len(points), dtype=int)
        c, s = math.cos(box_angle), math.sin(box_angle)
        for a in np.asarray(actions, dtype=int).tolist():  # a handful of agents, drawing only
            out = -dirs[a].numpy() * (side * (0.8 + 1.1 * counts[a]))
            lx, ly = points[a].numpy() + out
            counts[a] += 1
            centre = (box_pos[0] + c * lx - s * ly, box_pos[1] + s * lx + c * ly)
            img[_rect_mask(xs, ys, centre, box_angle, side / 2, side / 2)] = AGENT
    border = max(1, round(2 * scale))
    img[:border], img[-border:], img[:, :border], img[:, -border:] = WALL, WALL, WALL, WALL
    return img
