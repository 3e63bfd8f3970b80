"""A task's layout as a figure: the arena, the target (a moving one with its jitter's extremes) and obstacles,
the start pose with its jitter, the goal pose (and its point reflection, which scores the same), and the goal
quality around the target.

``plot.py task NAME`` draws it, so that a designer sees a new ``conf/task/*.yaml`` before training on it.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

from ..env import geometry  # noqa: E402
from ..env.schema import EnvConfig  # noqa: E402
from ..env.task import TaskConfig, rect_corners  # noqa: E402


def frame_arena(ax, arena_size: float) -> None:
    """The arena's walls and the axes of a figure in world px."""
    ax.add_patch(Rectangle((0, 0), arena_size, arena_size, fill=False, lw=2.5, edgecolor="0.2"))
    ax.set_xlim(-10, arena_size + 10)
    ax.set_ylim(-10, arena_size + 10)
    ax.set_aspect("equal")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px)")


def draw_bodies(ax, task: TaskConfig) -> None:
    """The task's target (grey) and obstacles (dark, like the walls) on matplotlib axes in world px."""
    ax.add_patch(Polygon(task.target.corners(), closed=True, color="0.6", label="target"))
    for k, o in enumerate(task.obstacles):
        ax.add_patch(Polygon(o.corners(), closed=True, color="0.25", label="obstacle" if k == 0 else None))


def quality_map(task: TaskConfig, arena_size: float, resolution: int = 160) -> np.ndarray:
    """The goal quality q ``[resolution, resolution]`` of a box at each place of the arena, turned to the
    goal pose's angle (rows bottom to top): where touching the target at that angle scores well."""
    coords = (np.arange(resolution) + 0.5) * arena_size / resolution
    xs, ys = np.meshgrid(coords, coords)
    pos = np.stack([xs.ravel(), ys.ravel()], axis=1)
    _, angle = task.goal_pose()
    target = np.array(task.target.position)
    alpha = geometry.alpha(pos, np.full(len(pos), angle), target)
    beta = geometry.beta(pos, target, math.radians(task.target.angle_deg))
    return task.quality(alpha, beta).reshape(resolution, resolution)


def task_figure(task: TaskConfig, path: Path, env: EnvConfig | None = None) -> Path:
    env = env if env is not None else EnvConfig()
    s = env.arena_size
    fig, ax = plt.subplots(figsize=(5.6, 5.6), dpi=120)
    shade = ax.imshow(
        quality_map(task, s), extent=(0, s, 0, s), origin="lower", cmap="Greens", vmin=0, vmax=1, alpha=0.45
    )
    fig.colorbar(shade, ax=ax, fraction=0.046, pad=0.03, label="goal quality q at the goal angle")
    frame_arena(ax, s)
    draw_bodies(ax, task)
    target = task.target
    for dx, dy, da in ((-1, -1, -1), (1, 1, 1), (-1, 1, 1), (1, -1, -1)) if target.moves else ():
        corners = rect_corners(
            (target.position[0] + dx * target.jitter_px, target.position[1] + dy * target.jitter_px),
            target.angle_deg + da * target.jitter_deg,
            target.size,
        )
        ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor="0.45", lw=0.6, ls="--"))
    start = task.start
    for dx, dy, da in ((-1, -1, -1), (1, 1, 1), (-1, 1, 1), (1, -1, -1)):  # the jitter's extremes, faint
        corners = rect_corners(
            (start.position[0] + dx * start.jitter_px, start.position[1] + dy * start.jitter_px),
            start.angle_deg + da * start.jitter_deg,
            task.box.size,
        )
        ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor=(0.59, 0.37, 0.18, 0.35), lw=0.6))
    box = rect_corners(start.position, start.angle_deg, task.box.size)
    ax.add_patch(Polygon(box, closed=True, color=(0.59, 0.37, 0.18), label="box at its start"))
    ax.add_patch(Circle(start.position, env.sensor_range, fill=False, ls=":", lw=0.8, edgecolor="0.4"))
    (gx, gy), ga = task.goal_pose()
    goal = rect_corners((gx, gy), math.degrees(ga), task.box.size)
    ax.add_patch(Polygon(goal, closed=True, fill=False, ls="--", lw=1.4, edgecolor="tab:red", label="goal pose"))
    tx, ty = task.target.position
    twin = rect_corners((2 * tx - gx, 2 * ty - gy), math.degrees(ga) + 180, task.box.size)
    ax.add_patch(Polygon(twin, closed=True, fill=False, ls=":", lw=1.0, edgecolor="tab:red", label="scores the same"))
    ax.set_title(
        f"task {task.name}: goal on the target's {task.goal.face} face, offset {task.goal.offset:g} px, "
        f"at {task.goal.angle_deg:g}°",
        fontsize=8,
    )
    ax.legend(loc="upper left", fontsize=6)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
