"""``BoxPushEnv``: B independent box-pushing worlds, each pushed by a team of n agents, as a TorchRL env.

Contract (every tensor is batched; B worlds, n agents, obs = 76 or 75):

==============================  ===========  ==========================================================
key                             shape        meaning
==============================  ===========  ==========================================================
("agents", "observation")       [B, n, obs]  the shared state (sensor + α, β, ω, v), the same for all n
("agents", "action")            [B, n]       int64 in 0..5: the push region each agent pushes from
("agents", "reward")            [B, n, 1]    each agent's reward: the team reward R_tot (``reward.credit=shared``,
                                             the paper) or its difference reward R_tot − R₋ᵢ (``difference``)
done / terminated / truncated   [B, 1]       root flags; the same three under "agents" as [B, n, 1]
("info", term)                  [B, 1]       each reward term (``rewards.TERMS``), total, score (0–100),
                                             success (target reached), wall (wall touched this step),
                                             angular_speed (the box's |ω| after the step, rad/s)
==============================  ===========  ==========================================================

An episode terminates when the box touches the target (goal) or, with ``on_wall="end"``, a wall; it is
truncated after ``max_steps`` steps. Envs reset independently (``step_and_maybe_reset`` resets only the
finished ones). The only randomness is the task's optional start jitter and moving target, drawn from the
env's own generator seeded by ``set_seed``: a world's next start (and target) is drawn by the step that ends
its episode (its state is computed in the same pass as everyone's new state), any other reset draws when it
happens.

The per-step state math (sensor, α, β, distances, rewards) runs in numpy on ``[B]`` arrays: at these sizes
numpy's per-call overhead is a fraction of torch's, and the pymunk state arrives as numpy anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from . import geometry
from .credit import Counterfactuals
from .physics import PhysicsWorlds
from .render import render_frame
from .rewards import TERMS, reward_terms
from .schema import EnvConfig, RewardConfig, reward_preset
from .sensing import Sensor, state_vector
from .task import TaskConfig, check_in_arena, goal_quality, rect_corners_batch, task_preset


@dataclass
class _Restart:
    """Start poses drawn, and their states computed, by the step that finished the worlds ``index``."""

    index: np.ndarray
    position: np.ndarray
    angle: np.ndarray
    target: tuple[np.ndarray, np.ndarray] | None  # the worlds' new target poses (a moving target), else None
    obs: torch.Tensor
    dist: np.ndarray
    alpha: np.ndarray
    quality: np.ndarray


@dataclass
class _Now:
    """The current state's observation, distance and α (the next step's "old" ones), and a pending restart.

    A plain object: attribute writes on the env itself go through ``nn.Module.__setattr__`` (slow per step).
    """

    obs: torch.Tensor
    dist: np.ndarray
    alpha: np.ndarray
    quality: np.ndarray  # the task's goal quality q (the shaping potential's)
    pending_restart: _Restart | None = None


INFO_KEYS = (*TERMS, "total", "score")  # what reward_terms returns
INFO_FLAGS = ("success", "wall")
# the box's motion after the step: |ω| in rad/s (how fast it spins, whatever the reward makes of it)
INFO_MOTION = ("angular_speed",)


class BoxPushEnv(EnvBase):
    """B worlds × n agents. ``reward`` is a :class:`RewardConfig` or a preset name (``"full"``, …); ``task``
    a :class:`TaskConfig` or a task name (``"t"``: the paper's T, ``conf/task/<name>.yaml``)."""

    def __init__(
        self,
        cfg: EnvConfig | None = None,
        reward: RewardConfig | str = "full",
        batch_size: int = 1,
        seed: int | None = None,
        pose_repeat: int = 1,
        task: TaskConfig | str = "t",
        **overrides,
    ):
        if overrides:  # keyword overrides of single fields, validated like a config file
            cfg = EnvConfig(**{**(vars(cfg) if cfg is not None else {}), **overrides})
        cfg = cfg if cfg is not None else EnvConfig()
        if not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be an int >= 1, got {batch_size!r}")
        if pose_repeat < 1 or batch_size % pose_repeat:
            raise ValueError(f"pose_repeat ({pose_repeat}) must divide batch_size ({batch_size})")
        self.cfg = cfg
        # pose_repeat = R: a full reset gives worlds b and b' the same start pose when b // R == b' // R,
        # so R replicas evaluated side by side meet the same (jittered) test starts
        self.pose_repeat = pose_repeat
        self.reward_cfg = reward_preset(reward) if isinstance(reward, str) else reward
        if self.reward_cfg.shaped and self.reward_cfg.shaping_gamma is None:
            raise ValueError(
                "a shaped reward needs reward.shaping_gamma, the learner's γ (train.py sets it from algo.gamma; "
                "in Python: reward_preset('potential').with_gamma(0.99))"
            )
        self.task = task_preset(task) if isinstance(task, str) else task
        check_in_arena(self.task, cfg.arena_size)
        super().__init__(device="cpu", batch_size=torch.Size([batch_size]))
        B, n = batch_size, cfg.n_agents
        self.n_agents = n
        self.physics = PhysicsWorlds(cfg, self.task, B)
        # the worlds in which one agent held back, for difference rewards (env/credit.py)
        self.counterfactuals = Counterfactuals(cfg, self.task, B, n) if self.reward_cfg.credit == "difference" else None
        self.sensor = Sensor(cfg, self.task)
        box = self.task.box
        self._dv_table, self._dw_table = geometry.push_effect_tables(*box.size, cfg.impulse, box.mass)
        self.target_pos = np.array(self.task.target.position, dtype=np.float64)
        self.target_angle = math.radians(self.task.target.angle_deg)
        self._goal_directions = self.task.goal_directions()
        # A target that moves between episodes: each world's pose ([B, 2] px, [B] rad), else None
        self.targets = (
            (np.tile(self.target_pos, (B, 1)), np.full(B, self.target_angle)) if self.task.target.moves else None
        )
        self._dv_np, self._dw_np = self._dv_table.numpy(), self._dw_table.numpy()
        self.steps = torch.zeros(B, dtype=torch.int64)
        self._steps = self.steps.numpy()  # the same memory: numpy's view for the per-step arithmetic
        self._observe()
        self.rng = torch.Generator().manual_seed(0 if seed is None else seed)
        self._make_specs(B, n)
        # what step_and_maybe_reset's plain case takes: every entry (nodes too) of a reset's tensordict, the action
        self._step_input_keys = {*self._pack_reset(self._now.obs).keys(True), *self.action_keys}
        if seed is not None:
            self.set_seed(seed)

    # ---------------------------------------------------------------- specs
    def _make_specs(self, B: int, n: int) -> None:
        obs = self.cfg.obs_size
        info = {k: Unbounded((B, 1), dtype=torch.float32) for k in INFO_KEYS + INFO_MOTION}
        info.update({k: Categorical(2, (B, 1), dtype=torch.bool) for k in INFO_FLAGS})
        self.observation_spec = Composite(
            agents=Composite(observation=Unbounded((B, n, obs), dtype=torch.float32), shape=(B, n)),
            info=Composite(info, shape=(B,)),
            shape=(B,),
        )
        self.action_spec = Composite(
            agents=Composite(action=Categorical(geometry.N_ACTIONS, (B, n), dtype=torch.int64), shape=(B, n)),
            shape=(B,),
        )
        self.reward_spec = Composite(
            agents=Composite(reward=Unbounded((B, n, 1), dtype=torch.float32), shape=(B, n)), shape=(B,)
        )
        flags = lambda shape: {k: Categorical(2, shape, dtype=torch.bool) for k in ("done", "terminated", "truncated")}
        self.done_spec = Composite(**flags((B, 1)), agents=Composite(flags((B, n, 1)), shape=(B, n)), shape=(B,))

    # ---------------------------------------------------------------- state
    def _pose_terms(self, pos: np.ndarray, ang: np.ndarray, targets=None):
        """Distance to the target, α, β and the goal quality q (numpy ``[..., k]``) of poses ``[..., k, 2]``,
        ``[..., k]``; ``targets``: the k target poses ``([k, 2], [k])`` of a moving target (None: the task's)."""
        target_pos, target_angle = (self.target_pos, self.target_angle) if targets is None else targets
        a = geometry.alpha(pos, ang, target_pos)
        b = geometry.beta(pos, target_pos, target_angle)
        dist = np.hypot(target_pos[..., 0] - pos[..., 0], target_pos[..., 1] - pos[..., 1])
        return dist, a, b, goal_quality(a, b, self._goal_directions)

    def _state(self, pos: np.ndarray, ang: np.ndarray, w: np.ndarray, vx: np.ndarray, targets=None):
        """State vector (tensor ``[k, obs]``), distance to the target, α, β and q (numpy ``[k]``) of k poses;
        ``targets``: the k target poses ``([k, 2], [k])`` of a moving target (None: the task's one)."""
        dist, a, b, q = self._pose_terms(pos, ang, targets)
        corners = None if targets is None else rect_corners_batch(targets[0], targets[1], self.task.target.size)
        return state_vector(self.cfg, self.sensor.read(pos, ang, corners), a, b, w, vx), dist, a, b, q

    def _observe(self):
        """Recompute the cached state of every world from the physics (after placing boxes by hand)."""
        ph = self.physics
        obs, dist, a, b, q = self._state(ph.position, ph.angle, ph.angular_velocity, ph.velocity[:, 0], self.targets)
        self._now = _Now(obs, dist, a, q)
        return obs, dist, a, b

    def _pack(
        self,
        obs: torch.Tensor,
        terminated: torch.Tensor,
        truncated: torch.Tensor,
        info: dict[str, torch.Tensor],
        reward: torch.Tensor | None = None,
    ) -> TensorDict:
        B, n = self.batch_size[0], self.n_agents
        done = terminated | truncated
        per_agent = lambda x: x.view(B, 1, 1).expand(B, n, 1)
        agents = {
            "observation": obs.unsqueeze(1).expand(B, n, obs.shape[-1]),
            "done": per_agent(done),
            "terminated": per_agent(terminated),
            "truncated": per_agent(truncated),
        }
        if reward is not None:  # [B]: the team's, shared; [B, n]: each agent's own
            reward = reward.to(torch.float32)
            agents["reward"] = per_agent(reward) if reward.ndim == 1 else reward.view(B, n, 1)
        return TensorDict(
            {
                "agents": TensorDict(agents, batch_size=(B, n), device=self.device),
                "info": TensorDict({k: v.view(B, 1) for k, v in info.items()}, batch_size=(B,), device=self.device),
                "done": done.view(B, 1),
                "terminated": terminated.view(B, 1),
                "truncated": truncated.view(B, 1),
            },
            # on the env's device: step_and_maybe_reset otherwise copies the tensordict with .to() every step
            batch_size=(B,),
            device=self.device,
        )

    def _pack_reset(self, obs: torch.Tensor) -> TensorDict:
        """A start-of-episode tensordict: the observation, no flags set, every info term zero."""
        false = torch.zeros(self.batch_size[0], dtype=torch.bool)
        info = {k: torch.zeros_like(false, dtype=torch.float32) for k in INFO_KEYS + INFO_MOTION}
        info.update({k: false for k in INFO_FLAGS})
        return self._pack(obs, false, false, info)

    # ---------------------------------------------------------------- EnvBase API
    def _set_seed(self, seed: int | None) -> None:
        self.rng = torch.Generator().manual_seed(int(seed) if seed is not None else 0)
        if hasattr(self, "_now"):  # starts drawn ahead by a finishing step came from the old seed's generator
            self._now.pending_restart = None

    def _jittered(self, count: int, position, angle_deg: float, jitter_px: float, jitter_deg: float):
        """``count`` poses (``[count, 2]`` px, ``[count]`` rad): one pose, jittered uniformly by ± ``jitter_px``
        in x and y and ± ``jitter_deg``; a jitter of 0 draws nothing from the generator."""
        pos = torch.tensor(position, dtype=torch.float64).expand(count, 2).clone()
        ang = torch.full((count,), math.radians(angle_deg), dtype=torch.float64)
        if jitter_px > 0:
            pos += (torch.rand(count, 2, generator=self.rng, dtype=torch.float64) * 2 - 1) * jitter_px
        if jitter_deg > 0:
            ang += (torch.rand(count, generator=self.rng, dtype=torch.float64) * 2 - 1) * math.radians(jitter_deg)
        return pos.numpy(), ang.numpy()

    def start_poses(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` start poses: the task's, jittered uniformly if jitter is set."""
        s = self.task.start
        return self._jittered(count, s.position, s.angle_deg, s.jitter_px, s.jitter_deg)

    def target_poses(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` poses of a moving target: the task's, jittered uniformly (drawn after the starts)."""
        t = self.task.target
        return self._jittered(count, t.position, t.angle_deg, t.jitter_px, t.jitter_deg)

    def _draw_starts(self, index: np.ndarray):
        """Start poses for the worlds ``index``, and their target poses where the target moves (else None);
        a restart of every world repeats each draw ``pose_repeat`` times."""
        B, R = self.batch_size[0], self.pose_repeat
        k = B // R if index.size == B and R > 1 else index.size
        pos, ang = self.start_poses(k)
        targets = self.target_poses(k) if self.targets is not None else None
        if k < index.size:
            pos, ang = pos.repeat(R, 0), ang.repeat(R, 0)
            targets = None if targets is None else (targets[0].repeat(R, 0), targets[1].repeat(R, 0))
        return pos, ang, targets

    def _place_targets(self, index: np.ndarray, targets) -> None:
        if targets is not None:
            self.physics.set_target(index, *targets)
            if self.counterfactuals is not None:
                self.counterfactuals.set_target(index, *targets)
            self.targets[0][index], self.targets[1][index] = targets

    def _restart(self, index: np.ndarray) -> None:
        """Put the worlds ``index`` at (jittered) start poses and refresh their cached state.

        The step that finished these worlds already drew their starts and computed their states (one pass
        of the state math over B + k poses instead of a second pass over k); any other restart draws now.
        """
        now = self._now
        pending, now.pending_restart = now.pending_restart, None
        if index.size == 0:
            return
        if pending is not None and np.array_equal(pending.index, index):
            pos, ang, targets = pending.position, pending.angle, pending.target
            obs, dist, alpha, quality = pending.obs, pending.dist, pending.alpha, pending.quality
        else:
            pos, ang, targets = self._draw_starts(index)
            at_rest = np.zeros(index.size)
            obs, dist, alpha, _, quality = self._state(
                self.physics.as_placed(index, pos), ang, at_rest, at_rest, targets
            )
        self._place_targets(index, targets)
        self.physics.set_pose(index, pos, ang)
        self._steps[index] = 0
        if index.size == self.batch_size[0]:
            now.obs, now.dist, now.alpha, now.quality = obs, dist, alpha, quality
        else:
            # Out of place: the step that ended these episodes handed the cached tensor out as its "next"
            # observation, and the transition stored after this reset must keep its true final state (a
            # truncated episode bootstraps on it). Writing in place here once replaced it by the new start.
            now.obs = now.obs.index_put((torch.from_numpy(index),), obs)
            now.dist[index], now.alpha[index], now.quality[index] = (
                dist,
                alpha,
                quality,
            )  # numpy, never handed out: in place is safe

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        B = self.batch_size[0]
        mask = torch.ones(B, dtype=torch.bool)
        if tensordict is not None:
            if "_reset" in tensordict.keys():
                mask = tensordict.get("_reset").reshape(B, -1).any(-1)
            if ("agents", "_reset") in tensordict.keys(True):
                mask = mask & tensordict.get(("agents", "_reset")).reshape(B, -1).any(-1)
        self._restart(np.flatnonzero(mask.numpy()))
        return self._pack_reset(self._now.obs)

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Restart the finished worlds of a ``step_mdp`` tensordict: ``EnvBase.maybe_reset``'s result, cheaper.

        The generic version builds a full start-of-episode tensordict and merges it into every leaf with a
        masked ``where`` (a third of an env step at B = 256). The result is known without it: at the
        finished rows every leaf is 0 / False (what the generic merge pads, and what a start tensordict
        holds) except the observation, which is the new start's. When all worlds finish at once the generic
        path keeps leaves a start does not set, such as the action; that case is left to it. Equal to the
        generic path leaf for leaf (tests/test_env.py). ``step_and_maybe_reset`` and TorchRL's collectors
        call this on the bare env (a ``TransformedEnv`` runs the generic path: correct, only slower).
        """
        done = tensordict.get("done", None)
        if done is None or "_reset" in tensordict.keys():
            return super().maybe_reset(tensordict)
        done = done.reshape(-1)
        if not bool(done.any()):
            return tensordict
        if bool(done.all()):  # TorchRL then updates instead of padding (keeps e.g. the action): same cost anyway
            return super().maybe_reset(tensordict)
        self._restart(np.flatnonzero(done.numpy()))
        key = ("agents", "observation")
        out = tensordict.exclude(key).apply(lambda x: x.masked_fill(done.view(-1, *([1] * (x.ndim - 1))), 0))
        obs = tensordict.get(key)
        if obs.stride(1) == 0:  # one row shared by the agents (as the step hands it out): merge B rows, not B × n
            out.set(key, torch.where(done.view(-1, 1), self._now.obs, obs[:, 0]).unsqueeze(1).expand_as(obs))
        else:
            out.set(key, torch.where(done.view(-1, 1, 1), self._now.obs.unsqueeze(1), obs))
        return out

    def step_and_maybe_reset(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
        """``EnvBase.step_and_maybe_reset``'s result, without its generic bookkeeping.

        For the tensordicts this env hands out (with an action added), TorchRL's ``step`` and ``step_mdp`` only
        check what ``_step`` already guarantees (every done key present, the reward in its spec's shape) and
        copy the step's output and the action into a new root without the reward: about a sixth of a small
        team's env step.
        Anything else goes the generic way: a tensordict with other entries (a policy's Q-values, a collector's
        ids, non-tensor data, an empty sub-tensordict, a ``"next"`` preset, partial steps), another shape or
        device, type checks, post-step hooks or a compiled step.
        Equal to the generic path leaf for leaf (tests/test_env.py)."""
        if not self._plain_step(tensordict):
            return super().step_and_maybe_reset(tensordict)
        out = self._step(tensordict)
        tensordict.set("next", out)
        # step_mdp's next root: the step's output and the action taken, its tensors shared and its structure
        # its own (the generic maybe_reset, when every world finishes, updates the root in place)
        root = out.exclude(*self.reward_keys).clone(recurse=False)
        for key in self.action_keys:
            root.set(key, tensordict.get(key))
        return tensordict, self.maybe_reset(root)

    def _plain_step(self, tensordict: TensorDictBase) -> bool:
        if self.run_type_checks or self._post_step_mdp_hooks is not None:
            return False
        if self.__dict__.get("_torchrl_native_autoreset", False) or "_compiled_step_and_maybe_reset" in self.__dict__:
            return False
        if tensordict.batch_size != self.batch_size or tensordict.device != self.device:
            return False
        return set(tensordict.keys(True)) == self._step_input_keys

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        action = tensordict.get(("agents", "action"))
        B = self.batch_size[0]
        if action.shape != (B, self.n_agents):
            raise ValueError(f"('agents', 'action') must have shape {(B, self.n_agents)}, got {tuple(action.shape)}")
        a = action.numpy().astype(np.int64, copy=False)  # an index into the push tables (bool too, as 0/1)
        if action.dtype.is_floating_point or a.min() < 0 or a.max() >= geometry.N_ACTIONS:
            bad = a[(a < 0) | (a >= geometry.N_ACTIONS)].flatten()[:5].tolist()
            raise ValueError(f"actions must be integers in 0..{geometry.N_ACTIONS - 1}, got {bad or action.dtype}")
        now = self._now
        now.pending_restart = None  # a restart belongs to the step right before it
        alpha_old, dist_old, quality_old = now.alpha, now.dist, now.quality  # of the current state
        ph = self.physics
        held_back = (  # the same step without each agent's push, from the same state (before the real step)
            None if self.counterfactuals is None else self.counterfactuals.step(ph, a, self._dv_np, self._dw_np)
        )
        ph.step(self._dv_np[a].sum(1), self._dw_np[a].sum(1))
        wall, goal = ph.wall_contact.copy(), ph.target_contact.copy()
        self._steps += 1
        terminated = goal | (wall & (self.cfg.on_wall == "end"))
        truncated = (self._steps >= self.cfg.max_steps) & ~terminated
        finished = np.flatnonzero(terminated | truncated)
        pos, ang, w, vx = ph.position, ph.angle, ph.angular_velocity, ph.velocity[:, 0]
        targets = self.targets  # this step's, then the restarts' new ones
        if finished.size:  # draw the restarts maybe_reset will ask for: their states join this one pass
            start_pos, start_ang, new_targets = self._draw_starts(finished)
            at_rest = np.zeros(finished.size)
            pos = np.concatenate([pos, ph.as_placed(finished, start_pos)])
            ang, w, vx = np.concatenate([ang, start_ang]), np.concatenate([w, at_rest]), np.concatenate([vx, at_rest])
            if targets is not None:
                targets = tuple(np.concatenate([now_, new]) for now_, new in zip(targets, new_targets))
        obs, dist, alpha, _, quality = self._state(pos, ang, w, vx, targets)
        if finished.size:
            now.pending_restart = _Restart(
                finished, start_pos, start_ang, new_targets, obs[B:], dist[B:], alpha[B:], quality[B:]
            )
            obs, dist, alpha, quality = obs[:B], dist[:B], alpha[:B], quality[:B]
        now.obs, now.dist, now.alpha, now.quality = obs, dist, alpha, quality
        terms = reward_terms(
            self.reward_cfg, dist_old, dist, alpha_old, alpha, quality, wall, goal, quality_old, terminated
        )
        info = {k: torch.from_numpy(terms[k].astype(np.float32)) for k in INFO_KEYS}
        info.update(success=torch.from_numpy(goal), wall=torch.from_numpy(wall))
        info["angular_speed"] = torch.from_numpy(np.abs(ph.angular_velocity).astype(np.float32))
        reward = info["total"]
        if held_back is not None:
            reward = torch.from_numpy(
                self._difference_rewards(terms["total"], held_back, dist_old, alpha_old, quality_old)
            )
        return self._pack(obs, torch.from_numpy(terminated), torch.from_numpy(truncated), info, reward=reward)

    def _difference_rewards(self, total, held_back, dist_old, alpha_old, quality_old) -> np.ndarray:
        """D_i = R − R₋ᵢ ``[B, n]`` (float32) from the team reward ``total [B]`` and the worlds in which one
        agent held back (``Counterfactuals.step``'s poses and contacts ``[n, B]``), scored like the real step
        against this step's targets (a moving target's restart poses come after)."""
        pos, ang, wall, goal = held_back
        dist, alpha, _, quality = self._pose_terms(pos, ang, self.targets)
        terminated = goal | (wall & (self.cfg.on_wall == "end"))
        r_without = reward_terms(
            self.reward_cfg, dist_old, dist, alpha_old, alpha, quality, wall, goal, quality_old, terminated
        )["total"]
        return (total - r_without).T.astype(np.float32)

    # ---------------------------------------------------------------- exact save/restore, rendering
    def world_state(self) -> dict:
        state = {"physics": self.physics.get_state(), "steps": self.steps.clone(), "rng": self.rng.get_state()}
        if self.targets is not None:
            state["targets"] = tuple(t.copy() for t in self.targets)
        return state

    def load_world_state(self, state: dict) -> None:
        self.physics.set_state(state["physics"])
        self.steps.copy_(state["steps"])
        self.rng.set_state(state["rng"])
        if self.targets is not None:
            self._place_targets(np.arange(self.batch_size[0]), state["targets"])
        self._observe()  # the cached state (and no pending restart) of the loaded worlds

    def subset(self, index) -> BoxPushEnv:
        """A new env of the worlds ``index`` (in that order, renumbered 0..k-1): their box states, step
        counters and the start-jitter generator's state carry over (how the trainer retires finished
        replicas). Positions move to the new worlds' places in the shared space, which may round in the
        last bit; call ``observe()`` for the observation to act on."""
        index = np.asarray(index, dtype=np.int64).reshape(-1)
        if index.size == 0 or index.min() < 0 or index.max() >= self.batch_size[0]:
            raise IndexError(f"a subset needs world indices in 0..{self.batch_size[0] - 1}, got {index.tolist()}")
        env = BoxPushEnv(self.cfg, self.reward_cfg, batch_size=int(index.size), task=self.task)
        physics = {k: v[index] for k, v in self.physics.get_state().items()}
        physics["position"] = physics["position"] - self.physics.offsets[index] + env.physics.offsets
        state = {"physics": physics, "steps": self.steps[torch.from_numpy(index)], "rng": self.rng.get_state()}
        if self.targets is not None:
            state["targets"] = tuple(t[index] for t in self.targets)
        env.load_world_state(state)
        return env

    def goal_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Each world's goal pose of the box: centres ``[B, 2]`` px and angles ``[B]`` rad (it moves with a
        moving target)."""
        B = self.batch_size[0]
        gx, gy = self.task.goal_in_target_frame()
        if self.targets is None:
            (x, y), a = self.task.goal_pose()
            return np.tile([x, y], (B, 1)), np.full(B, a)
        (tx, ty), ta = self.targets[0].T, self.targets[1]
        c, s = np.cos(ta), np.sin(ta)
        pos = np.stack([tx + c * gx - s * gy, ty + s * gx + c * gy], axis=1)
        return pos, ta + math.radians(self.task.goal.angle_deg)

    def target_pose(self, index: int) -> tuple[tuple[float, float], float]:
        """World ``index``'s target pose: centre (px) and angle (rad)."""
        if self.targets is None:
            return tuple(self.target_pos), self.target_angle
        return tuple(self.targets[0][index]), float(self.targets[1][index])

    def observe(self) -> TensorDict:
        """The current observation of every world without stepping (after ``load_world_state`` or
        ``subset``, which refresh the cached state; after placing boxes by hand, call ``_observe`` first)."""
        return self._pack_reset(self._now.obs)

    def render(self, index: int = 0, actions: torch.Tensor | None = None, size: int = 400) -> np.ndarray:
        """An RGB frame ``[size, size, 3]`` (uint8) of world ``index``; ``actions [n]`` draws the agents."""
        if not 0 <= index < self.batch_size[0]:
            raise IndexError(f"world index {index} outside 0..{self.batch_size[0] - 1}")
        return render_frame(
            self.cfg,
            self.task,
            self.physics.position[index],
            float(self.physics.angle[index]),
            None if actions is None else np.asarray(actions).reshape(-1),
            size=size,
            target_pose=self.target_pose(index),
        )
