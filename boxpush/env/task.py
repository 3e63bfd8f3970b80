"""The task: which bodies stand in the world, where the box starts, and which pose of it is the goal.

A task is one YAML file in ``conf/task/`` (``task=<name>``), merged onto :class:`TaskConfig`; the paper's T
is ``conf/task/t.yaml``. Every body is a rectangle with local x along its first size and local y along its
second, placed at a centre and an angle (degrees, counter-clockwise); the walls stay the arena's border
(``env.arena_size``).

* ``target``: the static box the moving box is assembled against. It is what the sensor reads as *target*,
  its centre is what the distance reward and α, β refer to, and touching it ends the episode. Its pose may
  be drawn anew each episode (``jitter_px``, ``jitter_deg``); the goal pose moves with it.
* ``obstacles``: further static boxes. The sensor reads them as *obstacle*, as it reads walls, and a contact
  counts as a wall contact (the collision penalty; the episode ends with ``env.on_wall=end``).
* ``start``: the moving box's start pose and its uniform per-episode jitter.
* ``goal``: the moving box's pose against the target, in the target's frame: it touches the target's
  ``face`` (left/right: the target's −x/+x side, bottom/top: its −y/+y end), its centre ``offset`` px along
  the face from the face's middle (counter-clockwise around the target positive), its angle ``angle_deg``
  relative to the target's.

The goal's quality, 0–1, is the paper's Eq. 9 generalised: with α* and β* the α and β of the goal pose,
``q = |cos(α − α*)|·|cos(β − β*)|``. For the T (α* = −90°, β* = 180°) that is the paper's |sin α|·|cos β|,
to the last bit (the goal directions are exact unit vectors: see :meth:`TaskConfig.quality`). The |cos| make
q = 1 both at the goal pose and at its point reflection through the target's centre (the box and the target
are symmetric under a half turn), and the goal reward and the score (100·q at target contact) use it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import require

# Outward unit normals of the target's faces in its own frame.
FACES = {"left": (-1.0, 0.0), "right": (1.0, 0.0), "bottom": (0.0, -1.0), "top": (0.0, 1.0)}
TASKS_DIR = Path(__file__).resolve().parents[2] / "conf" / "task"  # the presets: one YAML file per task


def cos_sin_deg(angle_deg: float) -> tuple[float, float]:
    """cos and sin of an angle in degrees, exact at multiples of 90° (``math.cos(math.pi / 2)`` is 6e-17,
    which would put a last-bit difference into the T's quality)."""
    quarter = angle_deg / 90.0
    if quarter == round(quarter):
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(round(quarter)) % 4]
    a = math.radians(angle_deg)
    return math.cos(a), math.sin(a)


@dataclass
class RectConfig:
    """A static rectangle: ``size`` [width along local x, length along local y] px, centre, angle."""

    size: list
    position: list
    angle_deg: float = 0.0

    def corners(self) -> np.ndarray:
        """World corners ``[4, 2]``, counter-clockwise."""
        return rect_corners(self.position, self.angle_deg, self.size)


@dataclass
class TargetConfig(RectConfig):
    """The target: a rectangle whose pose may be drawn per episode, uniformly within ± ``jitter_px`` of its
    position in x and y and ± ``jitter_deg`` of its angle (0 and 0: it stands still, as in the paper)."""

    jitter_px: float = 0.0
    jitter_deg: float = 0.0

    @property
    def moves(self) -> bool:
        return self.jitter_px > 0 or self.jitter_deg > 0

    def margin(self) -> float:
        """How far a point of the target can move from its nominal place under the jitter (px, a bound)."""
        return math.sqrt(2) * self.jitter_px + math.hypot(*self.size) / 2 * math.radians(self.jitter_deg)


@dataclass
class BoxConfig:
    size: list
    mass: float


@dataclass
class StartConfig:
    position: list
    angle_deg: float = 0.0
    jitter_px: float = 0.0
    jitter_deg: float = 0.0


@dataclass
class GoalConfig:
    face: str
    angle_deg: float
    offset: float = 0.0


def rect_corners(position, angle_deg: float, size) -> np.ndarray:
    c, s = cos_sin_deg(angle_deg)
    hw, hl = size[0] / 2, size[1] / 2
    local = np.array([[-hw, -hl], [hw, -hl], [hw, hl], [-hw, hl]])
    return np.asarray(position, dtype=np.float64) + local @ np.array([[c, s], [-s, c]])


def rect_corners_batch(position: np.ndarray, angle: np.ndarray, size) -> np.ndarray:
    """Corners ``[k, 4, 2]`` (counter-clockwise) of k rectangles of one size at ``position [k, 2]``,
    ``angle [k]`` (radians)."""
    hw, hl = size[0] / 2, size[1] / 2
    local = np.array([[-hw, -hl], [hw, -hl], [hw, hl], [-hw, hl]])
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    x = position[:, None, 0] + c * local[:, 0] - s * local[:, 1]
    y = position[:, None, 1] + s * local[:, 0] + c * local[:, 1]
    return np.stack([x, y], axis=-1)


def rects_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Whether two convex polygons (corners ``[k, 2]``) overlap by more than touching, with ``b`` grown by
    ``margin`` px along every separating axis (separating-axis test on both polygons' edge normals)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            norm = math.hypot(nx, ny)
            pa, pb = a @ np.array([nx, ny]) / norm, b @ np.array([nx, ny]) / norm
            if pa.max() <= pb.min() - margin or pb.max() + margin <= pa.min():
                return False
    return True


@dataclass
class TaskConfig:
    """One task (a YAML file in ``conf/task/``; the keys are documented in ``conf/task/t.yaml``)."""

    name: str
    box: BoxConfig
    target: TargetConfig
    start: StartConfig
    goal: GoalConfig
    obstacles: list[RectConfig] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name, part in (("box", BoxConfig), ("target", TargetConfig), ("start", StartConfig), ("goal", GoalConfig)):
            if isinstance(getattr(self, name), dict):  # from a saved file (asdict), not from Hydra
                setattr(self, name, part(**getattr(self, name)))
        self.obstacles = [RectConfig(**o) if isinstance(o, dict) else o for o in self.obstacles]
        require(bool(self.name), "task.name must be set (the task's name in records and folder names)")
        _size("task.box.size", self.box.size)
        require(self.box.mass > 0, f"task.box.mass must be positive, got {self.box.mass}")
        for key, rect in self.bodies():
            _size(f"{key}.size", rect.size)
            _pair(f"{key}.position", rect.position)
        _pair("task.start.position", self.start.position)
        require(self.start.jitter_px >= 0, f"task.start.jitter_px must be >= 0, got {self.start.jitter_px}")
        require(self.start.jitter_deg >= 0, f"task.start.jitter_deg must be >= 0, got {self.start.jitter_deg}")
        require(self.target.jitter_px >= 0, f"task.target.jitter_px must be >= 0, got {self.target.jitter_px}")
        require(self.target.jitter_deg >= 0, f"task.target.jitter_deg must be >= 0, got {self.target.jitter_deg}")
        require(
            self.goal.face in FACES,
            f"task.goal.face must be one of {', '.join(FACES)}, got {self.goal.face!r}",
        )
        self.box.size = [float(v) for v in self.box.size]
        for _, rect in self.bodies():
            rect.size, rect.position = [float(v) for v in rect.size], [float(v) for v in rect.position]
        self.start.position = [float(v) for v in self.start.position]
        along = self.target.size[1] if FACES[self.goal.face][0] else self.target.size[0]  # the face's length
        low, high = self._goal_contact_span()
        require(
            low < along / 2 and high > -along / 2,
            f"task.goal.offset {self.goal.offset} puts the box beside the target's {self.goal.face} face "
            f"(where it would touch the face's plane, {low:g} to {high:g} px along it, misses the face's "
            f"{-along / 2:g} to {along / 2:g})",
        )
        # a moving target and the goal pose, which moves with it, are checked at every pose they can take
        named = list(self.bodies())
        for i, (key_a, a) in enumerate(named):
            for key_b, b in named[i + 1 :]:
                margin = self.target.margin() if i == 0 else 0.0
                require(not rects_overlap(a.corners(), b.corners(), margin), f"{key_a} overlaps {key_b}")
        goal_pos, goal_angle = self.goal_pose()
        goal = rect_corners(goal_pos, math.degrees(goal_angle), self.box.size)
        for key, rect in named[1:]:
            require(not rects_overlap(goal, rect.corners(), self.goal_margin()), f"task.goal puts the box into {key}")

    def goal_margin(self) -> float:
        """How far a point of the box at its goal pose can move under the target's jitter (px, a bound)."""
        reach = math.hypot(*self.goal_in_target_frame()) + math.hypot(*self.box.size) / 2
        return math.sqrt(2) * self.target.jitter_px + reach * math.radians(self.target.jitter_deg)

    def updated(self, changes: dict) -> TaskConfig:
        """A validated copy with dotted keys changed, e.g. ``{"start.jitter_px": 0.0}``."""
        data = asdict(self)
        for key, value in changes.items():
            node = data
            *path, last = key.split(".")
            for part in path:
                require(isinstance(node, dict) and part in node, f"task has no key {key!r}")
                node = node[part]
            require(isinstance(node, dict) and last in node, f"task has no key {key!r}")
            node[last] = value
        return TaskConfig(**data)

    def bodies(self):
        """``(key, rectangle)`` of the target, then each obstacle: the static bodies besides the walls."""
        yield "task.target", self.target
        for i, o in enumerate(self.obstacles):
            yield f"task.obstacles[{i}]", o

    def _goal_box_extent(self) -> tuple[float, float]:
        """The moving box's half extents along the goal face's normal and along the face, at the goal angle."""
        c, s = cos_sin_deg(self.goal.angle_deg)
        nx, ny = FACES[self.goal.face]
        hw, hl = self.box.size[0] / 2, self.box.size[1] / 2
        # the box's local axes in the target frame are (c, s) and (−s, c)
        normal = abs(nx * c + ny * s) * hw + abs(-nx * s + ny * c) * hl
        tangent = abs(-ny * c + nx * s) * hw + abs(ny * s + nx * c) * hl
        return normal, tangent

    def _goal_contact_span(self) -> tuple[float, float]:
        """Where along the goal face (px from its middle) the box at its goal pose meets the face's plane: its
        corners nearest the face (one corner of a tilted box, a whole side of a square-on one)."""
        gx, gy = self.goal_in_target_frame()
        corners = rect_corners((gx, gy), self.goal.angle_deg, self.box.size)  # in the target's frame
        nx, ny = FACES[self.goal.face]
        normal, tangent = corners @ np.array([nx, ny]), corners @ np.array([-ny, nx])
        touching = tangent[normal <= normal.min() + 1e-9]
        return float(touching.min()), float(touching.max())

    def goal_in_target_frame(self) -> tuple[float, float]:
        """The goal centre of the moving box in the target's frame (px)."""
        nx, ny = FACES[self.goal.face]
        half_target = self.target.size[0] / 2 if nx else self.target.size[1] / 2
        distance = half_target + self._goal_box_extent()[0]
        # the tangent is the normal turned by +90°: counter-clockwise around the target
        return distance * nx - self.goal.offset * ny, distance * ny + self.goal.offset * nx

    def goal_pose(self) -> tuple[tuple[float, float], float]:
        """The goal pose of the moving box in the world: centre (px) and angle (radians)."""
        gx, gy = self.goal_in_target_frame()
        c, s = cos_sin_deg(self.target.angle_deg)
        tx, ty = self.target.position
        return (tx + c * gx - s * gy, ty + s * gx + c * gy), math.radians(self.target.angle_deg + self.goal.angle_deg)

    def goal_directions(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """(cos α*, sin α*) and (cos β*, sin β*): the goal pose's α and β as unit vectors. β* is the direction
        of the goal centre in the target's frame; α* that of the target centre seen from the goal centre in
        the box's frame. Divided by their own length, axis-aligned ones come out exactly 0 and ±1."""
        gx, gy = self.goal_in_target_frame()
        r = math.hypot(gx, gy)
        c, s = cos_sin_deg(self.goal.angle_deg)
        ax, ay = -gx * c - gy * s, gx * s - gy * c  # −(gx, gy) rotated by −angle
        return (ax / r, ay / r), (gx / r, gy / r)

    def quality(self, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """q = |cos(α − α*)|·|cos(β − β*)| ∈ [0, 1] (float64 numpy ``[...]``): :func:`goal_quality`."""
        return goal_quality(alpha, beta, self.goal_directions())


def goal_quality(alpha: np.ndarray, beta: np.ndarray, directions) -> np.ndarray:
    """q = |cos(α − α*)|·|cos(β − β*)| from the cos/sin expansion, ``directions`` being
    :meth:`TaskConfig.goal_directions` (the env computes them once, not every step)."""
    (ca, sa), (cb, sb) = directions
    return np.abs((np.cos(alpha) * ca + np.sin(alpha) * sa) * (np.cos(beta) * cb + np.sin(beta) * sb))


def _pair(name: str, value) -> None:
    require(len(value) == 2, f"{name} must have 2 entries, got {list(value)}")


def _size(name: str, value) -> None:
    _pair(name, value)
    require(all(float(v) > 0 for v in value), f"{name} must be positive, got {list(value)}")


def check_in_arena(task: TaskConfig, arena_size: float) -> None:
    """Refuse, with one line naming the key, a task whose bodies leave the arena or whose box, anywhere its
    start jitter can put it, touches a wall or a static body (a start pose must be free)."""
    s = arena_size
    inside = lambda corners, margin=0.0: bool(((corners > margin) & (corners < s - margin)).all())
    for key, rect in task.bodies():
        margin = task.target.margin() if rect is task.target else 0.0
        require(inside(rect.corners(), margin), f"{key} at {rect.position} does not lie inside the {s:g}-px arena")
    start = task.start
    require(
        0 < start.position[0] < s and 0 < start.position[1] < s,
        f"task.start.position {start.position} lies outside the arena",
    )
    # The jitter moves the centre by up to jitter_px in x and in y and turns the box by up to jitter_deg.
    # Walls: the box's x and y half extents over that range of angles (sampled every 0.05° at most).
    hw, hl = task.box.size[0] / 2, task.box.size[1] / 2
    turns = np.radians(
        start.angle_deg + np.linspace(-start.jitter_deg, start.jitter_deg, 2 + int(40 * start.jitter_deg))
    )
    half_x = (hw * np.abs(np.cos(turns)) + hl * np.abs(np.sin(turns))).max() + start.jitter_px
    half_y = (hw * np.abs(np.sin(turns)) + hl * np.abs(np.cos(turns))).max() + start.jitter_px
    (x, y) = start.position
    require(
        half_x < x < s - half_x and half_y < y < s - half_y,
        f"task.start.position {start.position} (with jitter {start.jitter_px} px, {start.jitter_deg}°) "
        "lets the box touch a wall at reset",
    )
    # Static bodies (any angle): the box stays within the nominal one grown by √2·jitter_px plus the arc its
    # corners sweep, a bound on the safe side.
    margin = math.sqrt(2) * start.jitter_px + math.hypot(hw, hl) * math.radians(start.jitter_deg)
    box = rect_corners(start.position, start.angle_deg, task.box.size)
    for key, rect in task.bodies():
        require(
            not rects_overlap(box, rect.corners(), margin + (task.target.margin() if rect is task.target else 0.0)),
            f"task.start.position {start.position} (with jitter {start.jitter_px} px, {start.jitter_deg}°) "
            f"lets the box touch {key} at reset",
        )
    goal_pos, goal_angle = task.goal_pose()
    require(
        inside(rect_corners(goal_pos, math.degrees(goal_angle), task.box.size), task.goal_margin()),
        f"task.goal puts the box at {[round(v, 1) for v in goal_pos]}, outside the {s:g}-px arena",
    )


def task_names() -> list[str]:
    return sorted(p.stem for p in TASKS_DIR.glob("*.yaml"))


def task_preset(name: str) -> TaskConfig:
    """The task ``conf/task/<name>.yaml`` (or a YAML file's path) as a validated :class:`TaskConfig` (the one
    definition of each preset: the Python API reads the same files Hydra composes)."""
    from omegaconf import OmegaConf  # the config layer's dependency anyway; only the Python API comes here

    path = Path(name) if str(name).endswith((".yaml", ".yml")) else TASKS_DIR / f"{name}.yaml"
    require(path.is_file(), f"unknown task {name!r}; known: {', '.join(task_names())} (or a .yaml file's path)")
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TaskConfig), OmegaConf.load(path)))
