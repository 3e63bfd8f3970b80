"""B independent pymunk worlds stepped together.

All B worlds live in one ``pymunk.Space``, each shifted by its own offset far enough that no two worlds
can touch. One ``space.step`` then advances every world, far faster than B separate spaces (one call
into chipmunk instead of B; ``benchmarks/env_throughput.py``); the worlds stay independent because their bodies never
share a contact, and the static walls, target and obstacles hang off the infinitely heavy static body (a
target that moves between episodes off a static body of its own per world, placed at each reset).
Positions are reported relative to each world's own origin.

A step: every world gets the sum of its agents' impulses as one velocity change (identical to applying
the impulses one by one, because they act at the same instant on a rigid body), then the space advances
``step_seconds`` in ``substeps`` equal substeps. Wall and target contacts are recorded by pymunk's
collision callbacks during the substeps (a touch that bounces away mid-step is still seen). Every step starts
without chipmunk's memory of the boxes (``_start_afresh``), as a world restored from a checkpoint does.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
from pymunk._chipmunk import lib as _cp  # see _read_state: pymunk has no batched body accessors

from .schema import EnvConfig
from .task import TaskConfig

BOX, WALL, TARGET = 1, 2, 3  # collision types; the task's obstacles are WALL: touching one is a wall contact
WALL_RADIUS = 1.0  # segment thickness; the walls' inner faces are at 1 px from the border lines


def _placed_vertices(size, position, angle_deg: float, shift_x: float) -> list[tuple[float, float]]:
    """A rectangle's vertices in the shared space: pymunk's own box vertices, turned and moved into place."""
    a = math.radians(angle_deg)
    x, y = position
    local = pymunk.Poly.create_box(None, tuple(size)).get_vertices()
    return [
        (shift_x + x + v.x * math.cos(a) - v.y * math.sin(a), y + v.x * math.sin(a) + v.y * math.cos(a)) for v in local
    ]


class PhysicsWorlds:
    """The pymunk side of the env: B worlds, their box states and their contacts."""

    def __init__(self, cfg: EnvConfig, task: TaskConfig, batch: int):
        if batch < 1:
            raise ValueError(f"the number of worlds must be >= 1, got {batch}")
        self.cfg = cfg
        self.task = task
        self.batch = batch
        self.dt = cfg.step_seconds / cfg.substeps
        self.space = pymunk.Space()  # zero gravity, damping 1.0 (none): velocity carries over between steps
        spacing = 2.0 * cfg.arena_size  # an empty arena's width between neighbours: no cross-world contact
        self.offsets = np.stack([np.arange(batch, dtype=np.float64) * spacing, np.zeros(batch)], axis=1)
        self.bodies: list[pymunk.Body] = []
        self.boxes: list[pymunk.Poly] = []
        w, l = task.box.size
        moment = pymunk.moment_for_box(task.box.mass, (w, l))
        s = cfg.arena_size
        static = self.space.static_body
        statics = ([] if task.target.moves else [(task.target, TARGET)]) + [(o, WALL) for o in task.obstacles]
        # A target that moves between episodes hangs off a static body of its own per world, placed by
        # set_target; a fixed one is a shape of the space's static body, like the walls.
        self.target_bodies: list[pymunk.Body] = []
        target_local = pymunk.Poly.create_box(None, tuple(task.target.size)).get_vertices()
        for i in range(batch):
            ox = float(self.offsets[i, 0])
            shapes = []
            for a, b in (((0, 0), (s, 0)), ((s, 0), (s, s)), ((s, s), (0, s)), ((0, s), (0, 0))):
                seg = pymunk.Segment(static, (a[0] + ox, a[1]), (b[0] + ox, b[1]), WALL_RADIUS)
                seg.collision_type = WALL
                shapes.append(seg)
            for rect, kind in statics:
                poly = pymunk.Poly(static, _placed_vertices(rect.size, rect.position, rect.angle_deg, ox))
                poly.collision_type = kind
                shapes.append(poly)
            if task.target.moves:
                target_body = pymunk.Body(body_type=pymunk.Body.STATIC)
                target_body.position = (ox + task.target.position[0], task.target.position[1])
                target_body.angle = math.radians(task.target.angle_deg)
                target = pymunk.Poly(target_body, target_local)
                target.collision_type = TARGET
                self.space.add(target_body)
                shapes.append(target)
                self.target_bodies.append(target_body)
            body = pymunk.Body(task.box.mass, moment)
            box = pymunk.Poly.create_box(body, (w, l))
            box.collision_type = BOX
            box.world_index = i
            body.position = (ox + task.start.position[0], task.start.position[1])
            self.space.add(*shapes, body, box)
            self.bodies.append(body)
            self.boxes.append(box)
        self._ptrs = [b._body for b in self.bodies]  # chipmunk handles for the fast accessors
        self.wall_contact = np.zeros(batch, dtype=bool)
        self.target_contact = np.zeros(batch, dtype=bool)
        self._touched = np.zeros(batch, dtype=bool)  # boxes a contact left state in, not renewed since
        # A touch ends the episode unless on_wall == "continue": then the first substep of a new contact
        # ("begin") is all we need to see. Resting contacts that carry over into the next step must count
        # again in "continue" mode, which needs the per-substep pre_solve callback (slower: Python per call).
        self.space.on_collision(BOX, TARGET, begin=self._touch, data=self.target_contact)
        if cfg.on_wall == "continue":
            self.space.on_collision(BOX, WALL, pre_solve=self._touch, data=self.wall_contact)
        else:
            self.space.on_collision(BOX, WALL, begin=self._touch, data=self.wall_contact)
        self.position = np.zeros((batch, 2))
        self.angle = np.zeros(batch)
        self.velocity = np.zeros((batch, 2))
        self.angular_velocity = np.zeros(batch)
        self._raw = np.zeros((batch, 6))  # the last read, in the shared space's coordinates
        self._read_state()

    @staticmethod
    def _touch(arbiter: pymunk.Arbiter, space: pymunk.Space, flags: np.ndarray) -> None:
        a, b = arbiter.shapes
        flags[a.world_index if a.collision_type == BOX else b.world_index] = True

    def _read_state(self, index: np.ndarray | None = None) -> None:
        # pymunk has no batched accessors, so this is one pass over the worlds (not over agents) per step.
        # Its Body properties build a Vec2d per read; chipmunk's own getters, which pymunk wraps, cost a
        # fraction of that, and this pass is most of the physics' Python overhead.
        rows = range(self.batch) if index is None else index.tolist()
        get_p, get_v, get_a, get_w = (
            _cp.cpBodyGetPosition,
            _cp.cpBodyGetVelocity,
            _cp.cpBodyGetAngle,
            _cp.cpBodyGetAngularVelocity,
        )
        flat = []
        for i in rows:
            ptr = self._ptrs[i]
            p, v = get_p(ptr), get_v(ptr)
            flat += (p.x, p.y, get_a(ptr), v.x, v.y, get_w(ptr))
        state = np.array(flat, dtype=np.float64).reshape(-1, 6)
        self._raw[rows] = state
        self.position[rows] = state[:, :2] - self.offsets[rows]
        self.angle[rows] = state[:, 2]
        self.velocity[rows] = state[:, 3:5]
        self.angular_velocity[rows] = state[:, 5]

    def raw_state(self) -> np.ndarray:
        """The box states as pymunk holds them, ``[B, 6]``: x, y in the shared space, angle, vx, vy, ω."""
        return self._raw

    def set_pose(
        self,
        index: np.ndarray,
        position: np.ndarray,
        angle: np.ndarray,
        velocity: np.ndarray | None = None,
        angular_velocity: np.ndarray | None = None,
    ) -> None:
        """Place the boxes of worlds ``index`` (at rest unless velocities are given)."""
        xy = (position + self.offsets[index]).tolist()
        ang = np.asarray(angle, dtype=np.float64).tolist()
        vel = np.zeros((len(index), 2)).tolist() if velocity is None else np.asarray(velocity).tolist()
        w = [0.0] * len(index) if angular_velocity is None else np.asarray(angular_velocity).tolist()
        for k, i in enumerate(index.tolist()):
            b = self.bodies[i]
            b.position, b.angle, b.velocity, b.angular_velocity = xy[k], ang[k], vel[k], w[k]
            self._new_box(i)
        self._read_state(index)

    def _new_box(self, i: int) -> None:
        """Give world i a fresh box body in the pose, and with the velocities, of the old one.

        A contact leaves state in the body that pymunk neither exposes nor resets when the body is moved:
        the bias velocity with which the solver pushed it out of the wall, applied in the next step's
        position update (measured: a box placed back at the start after a wall touch moved 0.007 px
        differently from the same box in a fresh space). A box placed anew, or restored from a checkpoint,
        must move as in a fresh space, where a resumed run's boxes are; a fresh body has no such state."""
        old_body, old_box = self.bodies[i], self.boxes[i]
        body = pymunk.Body(old_body.mass, old_body.moment)
        body.position, body.angle = old_body.position, old_body.angle
        body.velocity, body.angular_velocity = old_body.velocity, old_body.angular_velocity
        box = pymunk.Poly(body, old_box.get_vertices())
        box.collision_type, box.world_index = BOX, i
        self.space.remove(old_box, old_body)
        self.space.add(body, box)
        self.bodies[i], self.boxes[i], self._ptrs[i] = body, box, body._body
        self._touched[i] = False

    def set_target(self, index: np.ndarray, position: np.ndarray, angle: np.ndarray) -> None:
        """Move the targets of worlds ``index`` (only a task whose target moves has them to move)."""
        xy = (position + self.offsets[index]).tolist()
        for k, i in enumerate(index.tolist()):
            body = self.target_bodies[i]
            body.position, body.angle = xy[k], float(angle[k])
            self.space.reindex_shapes_for_body(body)

    def as_placed(self, index: np.ndarray, position: np.ndarray) -> np.ndarray:
        """The positions ``set_pose(index, position, …)`` will report: the shift into the shared space and
        back rounds in the last bit, and a state computed before placing must match one read after it."""
        return (position + self.offsets[index]) - self.offsets[index]

    def _start_afresh(self) -> None:
        """Give the space no memory of the boxes from before this step, as a restored world has none.

        Chipmunk keeps state per shape that pymunk neither exposes nor restores: its spatial index's pairs
        of overlapping bounding boxes, each with the collision id from which the next narrow-phase test
        starts, and the cached contacts (arbiters) with their accumulated impulses; and per body, the bias
        velocity of the last contact's push-out. A checkpoint cannot hold them and a restored world starts
        without them, so a world near the target (bounding boxes overlapping, no contact) or against a wall
        could move differently after a resume in the last bits, and a learner then drifts away. Starting
        every step without them makes an uninterrupted run step as a resumed one does: every box shape
        leaves the space and comes back (through chipmunk directly, so that pymunk's own bookkeeping stays as it
        is), and a box that touched anything in the last step also gets a fresh body (``_new_box``), unless
        it got one since (an episode that the contact ended placed it anew)."""
        for i in np.flatnonzero(self._touched).tolist():
            self._new_box(i)
        space, remove, add = self.space._space, _cp.cpSpaceRemoveShape, _cp.cpSpaceAddShape
        for box in self.boxes:
            remove(space, box._shape)
            add(space, box._shape)

    def step(self, dv_local: np.ndarray, dw: np.ndarray) -> None:
        """Apply per-world velocity changes (box frame ``[B, 2]``, rad/s ``[B]``), then advance one step."""
        self._start_afresh()
        c, s = np.cos(self.angle), np.sin(self.angle)
        vx = (self.velocity[:, 0] + c * dv_local[:, 0] - s * dv_local[:, 1]).tolist()
        vy = (self.velocity[:, 1] + s * dv_local[:, 0] + c * dv_local[:, 1]).tolist()
        w = (self.angular_velocity + dw).tolist()
        set_v, set_w = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity
        for ptr, x, y, wi in zip(self._ptrs, vx, vy, w):
            set_v(ptr, (x, y))
            set_w(ptr, wi)
        self.wall_contact[:] = False
        self.target_contact[:] = False
        for _ in range(self.cfg.substeps):
            self.space.step(self.dt)
        np.logical_or(self.wall_contact, self.target_contact, out=self._touched)
        self._read_state()

    def get_state(self) -> dict[str, np.ndarray]:
        """Exact box states, with positions in the shared space's own coordinates (no offset round trip)."""
        return {
            "position": np.array([tuple(b.position) for b in self.bodies]),
            "angle": np.array([b.angle for b in self.bodies]),
            "velocity": np.array([tuple(b.velocity) for b in self.bodies]),
            "angular_velocity": np.array([b.angular_velocity for b in self.bodies]),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore every box exactly (pymunk's free-body integration then continues bit for bit)."""
        for i, b in enumerate(self.bodies):
            b.position = tuple(map(float, state["position"][i]))
            b.angle = float(state["angle"][i])
            b.velocity = tuple(map(float, state["velocity"][i]))
            b.angular_velocity = float(state["angular_velocity"][i])
            self._new_box(i)
        self._read_state()
