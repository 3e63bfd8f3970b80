"""The box's sensor and the state vector shared by all agents (paper Table 1), vectorized over the batch.

Sensor: 24 equal sectors of 15° around the moving box's centre, in the box's frame (sector k covers
[k·15°, (k+1)·15°) counter-clockwise from the box's +x axis), reaching ``sensor_range`` px. A sector reads
*target* if any part of the target box lies inside it, else *obstacle* if any wall or any of the task's
obstacle boxes does, else *nothing*.

The test is exact, not sampled by rays: every scene element is a line segment (4 wall faces, 4 edges per
obstacle, 4 target edges); see :meth:`Sensor.sector_masks` for how a segment maps to the sectors it reaches.

State vector (3·n_sectors + len(``EnvConfig.obs_scalars``) values: 76 by default): the one-hot triples
(nothing, obstacle, target), then those of α/π, β/π, ω / angular_velocity_scale, v_x / velocity_scale that
``obs_scalars`` lists, in its order.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .geometry import rotate
from .physics import WALL_RADIUS
from .schema import EnvConfig
from .task import RectConfig, TaskConfig

NOTHING, OBSTACLE, TARGET = 0, 1, 2


def _corners(rect: RectConfig) -> torch.Tensor:
    hw, hl = rect.size[0] / 2, rect.size[1] / 2
    local = torch.tensor([[-hw, -hl], [hw, -hl], [hw, hl], [-hw, hl]], dtype=torch.float64)
    return torch.tensor(rect.position, dtype=torch.float64) + rotate(
        local, torch.tensor(math.radians(rect.angle_deg), dtype=torch.float64)
    )


def scene_segments(cfg: EnvConfig, task: TaskConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Start points ``[M, 2]`` and direction vectors ``[M, 2]`` of the 4 wall faces, the 4 edges of each
    obstacle, then the 4 target edges (M = 8 + 4·obstacles)."""
    s, r = cfg.arena_size, WALL_RADIUS
    walls = torch.tensor([[r, r], [s - r, r], [s - r, s - r], [r, s - r]], dtype=torch.float64)
    polygons = [walls, *(_corners(o) for o in task.obstacles), _corners(task.target)]
    starts = torch.cat(polygons)
    ends = torch.cat([p.roll(-1, 0) for p in polygons])
    return starts, ends - starts


class Sensor:
    """Reads the sectors for a batch of box poses. The last 4 segments are the target's, the others the
    walls' and obstacles'.

    Works on numpy arrays: the inputs come from the physics as numpy, and at these sizes (``[B, 8]``)
    numpy's per-operation overhead is smaller than torch's, and the overhead is most of the sensor's time.
    """

    def __init__(self, cfg: EnvConfig, task: TaskConfig):
        self.range_sq = cfg.sensor_range**2
        starts, dirs = (t.numpy() for t in scene_segments(cfg, task))
        self.n_obstacle_segments = len(starts) - 4
        self.sx, self.sy = starts[:, 0], starts[:, 1]  # [M]
        self.dx, self.dy = dirs[:, 0], dirs[:, 1]
        self.dd = self.dx**2 + self.dy**2
        self.n_sectors = cfg.n_sectors
        self.width = 2 * math.pi / cfg.n_sectors
        self.bits = np.arange(cfg.n_sectors, dtype=np.int64)

    def segments(self, target_corners: np.ndarray | None):
        """Segment starts, directions and squared lengths: ``[M]`` each, or ``[k, M]`` where a moving target
        gives each of k rows its own corners ``[k, 4, 2]`` (the target's segments are the last 4)."""
        if target_corners is None:
            return self.sx, self.sy, self.dx, self.dy, self.dd
        k, w = len(target_corners), self.n_obstacle_segments
        ends = np.roll(target_corners, -1, axis=1)
        fixed = lambda a: np.broadcast_to(a[:w], (k, w))
        sx = np.concatenate([fixed(self.sx), target_corners[..., 0]], axis=1)
        sy = np.concatenate([fixed(self.sy), target_corners[..., 1]], axis=1)
        dx = np.concatenate([fixed(self.dx), ends[..., 0] - target_corners[..., 0]], axis=1)
        dy = np.concatenate([fixed(self.dy), ends[..., 1] - target_corners[..., 1]], axis=1)
        return sx, sy, dx, dy, dx**2 + dy**2

    def sector_masks(
        self, box_pos: np.ndarray, box_angle: np.ndarray, target_corners: np.ndarray | None = None
    ) -> np.ndarray:
        """Int64 ``[B, M]``: bit k is set where segment m reaches into sector k of world b.

        Each segment is clipped to the sensor disc (a quadratic in its parameter t). The clipped piece is
        seen from the centre under one arc of less than 180° (a straight line not through the centre sweeps
        its angle monotonically), so it meets exactly the sectors from the one holding its counter-clockwise-
        first end to the one holding its other end. That run of sectors is a bit mask rotated into place:
        all the work is on ``[B, M]`` arrays, nothing on ``[B, sectors, M]``.
        """
        sx, sy, dx, dy, dd = self.segments(target_corners)
        ax = sx - box_pos[:, :1]  # [B, M], segment starts relative to the sensor
        ay = sy - box_pos[:, 1:]
        ad = ax * dx + ay * dy
        disc = ad * ad - dd * (ax * ax + ay * ay - self.range_sq)
        root = np.sqrt(np.maximum(disc, 0.0))
        lo = np.maximum((-ad - root) / dd, 0.0)
        hi = np.minimum((-ad + root) / dd, 1.0)
        seen = (disc >= 0) & (lo <= hi)
        x0, y0 = ax + lo * dx, ay + lo * dy
        x1, y1 = ax + hi * dx, ay + hi * dy
        cross = x0 * y1 - y0 * x1
        ccw = cross >= 0
        start = np.arctan2(np.where(ccw, y0, y1), np.where(ccw, x0, x1))
        start += 4 * math.pi - np.mod(box_angle, 2 * math.pi)[:, None]  # in (π, 5π]: floor gives indices
        span = np.arctan2(np.abs(cross), x0 * x1 + y0 * y1)
        first = np.floor(start / self.width).astype(np.int64)
        count = np.floor((start + span) / self.width).astype(np.int64) - first + 1  # sectors covered
        first %= self.n_sectors
        run = (np.int64(1) << count) - 1
        mask = ((run << first) | (run >> (self.n_sectors - first))) & ((1 << self.n_sectors) - 1)
        return np.where(seen, mask, 0)

    def read(self, box_pos: np.ndarray, box_angle: np.ndarray, target_corners: np.ndarray | None = None) -> np.ndarray:
        """Sector classes ``[B, K]`` (int64: NOTHING, OBSTACLE or TARGET; target wins over obstacle);
        ``target_corners [B, 4, 2]``: each row's target where it moves (None: the task's fixed one)."""
        m = self.sector_masks(
            np.asarray(box_pos, dtype=np.float64), np.asarray(box_angle, dtype=np.float64), target_corners
        )
        w = self.n_obstacle_segments
        wall = np.bitwise_or.reduce(m[:, :w], axis=1)
        target = np.bitwise_or.reduce(m[:, w:], axis=1)
        wall = (wall[:, None] >> self.bits) & 1  # OBSTACLE == 1, NOTHING == 0
        target = (target[:, None] >> self.bits) & 1
        return np.where(target == 1, TARGET, wall)


_ONE_HOT = np.eye(3, dtype=np.float32)


def state_vector(
    cfg: EnvConfig,
    sectors: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    angular_velocity: np.ndarray,
    velocity_x: np.ndarray,
) -> torch.Tensor:
    """The float32 state ``[B, obs_size]`` every agent sees (built in numpy, handed out as a tensor)."""
    B, K = sectors.shape
    obs = np.empty((B, cfg.obs_size), dtype=np.float32)
    obs[:, : 3 * K] = _ONE_HOT[sectors].reshape(B, 3 * K)
    scalars = {
        "alpha": alpha / math.pi,
        "beta": beta / math.pi,
        "omega": angular_velocity / math.radians(cfg.angular_velocity_scale_deg),
        "v": velocity_x / cfg.velocity_scale,
    }
    for j, name in enumerate(cfg.obs_scalars, start=3 * K):  # the layout's order (EnvConfig.obs_scalars)
        obs[:, j] = scalars[name]
    return torch.from_numpy(obs)
