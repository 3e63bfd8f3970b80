"""The box's sensor and the state vector shared by all agents (paper Table 1), vectorized over the batch.

Sensor: 24 equal sectors of 15° around the moving box's centre, in the box's frame (sector k covers
[k·15°, (k+1)·15°) counter-clockwise from the box's +x axis), reaching ``sensor_range`` px. A sector reads
*target* if any part of the target box lies inside it, else *obstacle* if any wall does, else *nothing*.

The test is exact, not sampled by rays: every scene element is a line segment (4 wall faces, 4 target
edges); see :meth:`Sensor.sector_masks` for how a segment maps to the sectors it reaches.

State vector (76 values; 75 with ``include_beta=False``): the 24 one-hot triples (nothing, obstacle,
target), then α/π, β/π, ω / angular_velocity_scale, v_x / velocity_scale (the order: ``EnvConfig.obs_scalars``).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .geometry import rotate
from .physics import WALL_RADIUS
from .schema import EnvConfig

NOTHING, OBSTACLE, TARGET = 0, 1, 2


def scene_segments(cfg: EnvConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Start points ``[M, 2]`` and direction vectors ``[M, 2]`` of the 4 wall faces and the 4 target edges."""
    s, r = cfg.arena_size, WALL_RADIUS
    corners = torch.tensor([[r, r], [s - r, r], [s - r, s - r], [r, s - r]], dtype=torch.float64)
    hw, hl = cfg.target_size[0] / 2, cfg.target_size[1] / 2
    local = torch.tensor([[-hw, -hl], [hw, -hl], [hw, hl], [-hw, hl]], dtype=torch.float64)
    target = torch.tensor(cfg.target_position, dtype=torch.float64) + rotate(
        local, torch.tensor(math.radians(cfg.target_angle_deg), dtype=torch.float64)
    )
    starts = torch.cat([corners, target])
    ends = torch.cat([corners.roll(-1, 0), target.roll(-1, 0)])
    return starts, ends - starts


class Sensor:
    """Reads the sectors for a batch of box poses. Segments 0–3 are walls, 4–7 the target.

    Works on numpy arrays: the inputs come from the physics as numpy, and at these sizes (``[B, 8]``)
    numpy's per-operation overhead is about half of torch's, which makes the sensor about 2x faster.
    """

    N_WALL_SEGMENTS = 4

    def __init__(self, cfg: EnvConfig):
        self.range_sq = cfg.sensor_range**2
        starts, dirs = (t.numpy() for t in scene_segments(cfg))
        self.sx, self.sy = starts[:, 0], starts[:, 1]  # [M]
        self.dx, self.dy = dirs[:, 0], dirs[:, 1]
        self.dd = self.dx**2 + self.dy**2
        self.n_sectors = cfg.n_sectors
        self.width = 2 * math.pi / cfg.n_sectors
        self.bits = np.arange(cfg.n_sectors, dtype=np.int64)

    def sector_masks(self, box_pos: np.ndarray, box_angle: np.ndarray) -> np.ndarray:
        """Int64 ``[B, M]``: bit k is set where segment m reaches into sector k of world b.

        Each segment is clipped to the sensor disc (a quadratic in its parameter t). The clipped piece is
        seen from the centre under one arc of less than 180° (a straight line not through the centre sweeps
        its angle monotonically), so it meets exactly the sectors from the one holding its counter-clockwise-
        first end to the one holding its other end. That run of sectors is a bit mask rotated into place:
        all the work is on ``[B, M]`` arrays, nothing on ``[B, sectors, M]``.
        """
        ax = self.sx - box_pos[:, :1]  # [B, M], segment starts relative to the sensor
        ay = self.sy - box_pos[:, 1:]
        ad = ax * self.dx + ay * self.dy
        disc = ad * ad - self.dd * (ax * ax + ay * ay - self.range_sq)
        root = np.sqrt(np.maximum(disc, 0.0))
        lo = np.maximum((-ad - root) / self.dd, 0.0)
        hi = np.minimum((-ad + root) / self.dd, 1.0)
        seen = (disc >= 0) & (lo <= hi)
        x0, y0 = ax + lo * self.dx, ay + lo * self.dy
        x1, y1 = ax + hi * self.dx, ay + hi * self.dy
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

    def read(self, box_pos: np.ndarray, box_angle: np.ndarray) -> np.ndarray:
        """Sector classes ``[B, K]`` (int64: NOTHING, OBSTACLE or TARGET; target wins over obstacle)."""
        m = self.sector_masks(np.asarray(box_pos, dtype=np.float64), np.asarray(box_angle, dtype=np.float64))
        w = self.N_WALL_SEGMENTS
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
