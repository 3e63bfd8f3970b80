"""``BoxPushEnv``: B independent box-pushing worlds, each pushed by a team of n agents, as a TorchRL env.

Contract (every tensor is batched; B worlds, n agents, obs = 76 or 75):

==============================  ===========  ==========================================================
key                             shape        meaning
==============================  ===========  ==========================================================
("agents", "observation")       [B, n, obs]  the shared state (sensor + α, β, ω, v), the same for all n
("agents", "action")            [B, n]       int64 in 0..5: the push region each agent pushes from
("agents", "reward")            [B, n, 1]    the shared reward R_tot (the same for all n)
done / terminated / truncated   [B, 1]       root flags; the same three under "agents" as [B, n, 1]
("info", term)                  [B, 1]       distance, rotation, collision, goal, total, score (0–100),
                                             success (target reached), wall (wall touched this step)
==============================  ===========  ==========================================================

An episode terminates when the box touches the target (goal) or, with ``on_wall="end"``, a wall; it is
truncated after ``max_steps`` steps. Envs reset independently (``step_and_maybe_reset`` resets only the
finished ones). The only randomness is the optional start jitter, drawn from the env's own generator
seeded by ``set_seed``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from . import geometry
from .physics import PhysicsWorlds
from .render import render_frame
from .rewards import reward_terms
from .schema import EnvConfig, RewardConfig, reward_preset
from .sensing import Sensor, state_vector

INFO_KEYS = ("distance", "rotation", "collision", "goal", "total", "score")
INFO_FLAGS = ("success", "wall")


class BoxPushEnv(EnvBase):
    """B worlds × n agents. ``reward`` is a :class:`RewardConfig` or a preset name (``"full"``, …)."""

    def __init__(self, cfg: EnvConfig | None = None, reward: RewardConfig | str = "full",
                 batch_size: int = 1, seed: int | None = None, pose_repeat: int = 1, **overrides):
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
        super().__init__(device="cpu", batch_size=torch.Size([batch_size]))
        B, n = batch_size, cfg.n_agents
        self.n_agents = n
        self.physics = PhysicsWorlds(cfg, B)
        self.sensor = Sensor(cfg)
        self._dv_table, self._dw_table = geometry.push_effect_tables(*cfg.box_size, cfg.impulse, cfg.box_mass)
        self.target_pos = torch.tensor(cfg.target_position, dtype=torch.float64)
        self.target_angle = math.radians(cfg.target_angle_deg)
        self.steps = torch.zeros(B, dtype=torch.int64)
        self._observe()
        self.rng = torch.Generator().manual_seed(0 if seed is None else seed)
        self._make_specs(B, n)
        if seed is not None:
            self.set_seed(seed)

    # ---------------------------------------------------------------- specs
    def _make_specs(self, B: int, n: int) -> None:
        obs = self.cfg.obs_size
        info = {k: Unbounded((B, 1), dtype=torch.float32) for k in INFO_KEYS}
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
        self.done_spec = Composite(
            **flags((B, 1)), agents=Composite(flags((B, n, 1)), shape=(B, n)), shape=(B,)
        )

    # ---------------------------------------------------------------- state
    def _box(self, index: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        pos, ang = torch.from_numpy(self.physics.position), torch.from_numpy(self.physics.angle)
        return (pos, ang) if index is None else (pos[index], ang[index])

    def _observe(self, index: torch.Tensor | None = None):
        """State vector, distance to the target, α and β of all worlds (or of the worlds ``index``)."""
        pos, ang = self._box(index)
        a = geometry.alpha(pos, ang, self.target_pos)
        b = geometry.beta(pos, self.target_pos, self.target_angle)
        dist = torch.linalg.vector_norm(self.target_pos - pos, dim=-1)
        sectors = self.sensor.read(pos.numpy(), ang.numpy())
        w = torch.from_numpy(self.physics.angular_velocity)
        vx = torch.from_numpy(self.physics.velocity[:, 0])
        if index is not None:
            w, vx = w[index], vx[index]
        obs = state_vector(self.cfg, sectors, a, b, w, vx)
        if index is None:
            self._obs, self._dist, self._alpha = obs, dist, a
        else:
            # Out of place: the step that ended these episodes handed the cached tensors out as its "next"
            # observation, and the transition stored after this reset must keep its true final state (a
            # truncated episode bootstraps on it). Writing in place here once replaced it by the new start.
            self._obs = self._obs.index_put((index,), obs)
            self._dist = self._dist.index_put((index,), dist)
            self._alpha = self._alpha.index_put((index,), a)
        return obs, dist, a, b

    def _pack(self, obs: torch.Tensor, terminated: torch.Tensor, truncated: torch.Tensor,
              info: dict[str, torch.Tensor], reward: torch.Tensor | None = None) -> TensorDict:
        B, n = self.batch_size[0], self.n_agents
        done = terminated | truncated
        per_agent = lambda x: x.view(B, 1, 1).expand(B, n, 1)
        agents = {
            "observation": obs.unsqueeze(1).expand(B, n, obs.shape[-1]),
            "done": per_agent(done), "terminated": per_agent(terminated), "truncated": per_agent(truncated),
        }
        if reward is not None:
            agents["reward"] = per_agent(reward.to(torch.float32))
        return TensorDict(
            {
                "agents": TensorDict(agents, batch_size=(B, n), device=self.device),
                "info": TensorDict({k: v.view(B, 1) for k, v in info.items()}, batch_size=(B,), device=self.device),
                "done": done.view(B, 1), "terminated": terminated.view(B, 1), "truncated": truncated.view(B, 1),
            },
            # on the env's device: step_and_maybe_reset otherwise copies the tensordict with .to() every step
            batch_size=(B,), device=self.device,
        )

    def _pack_reset(self, obs: torch.Tensor) -> TensorDict:
        """A start-of-episode tensordict: the observation, no flags set, every info term zero."""
        false = torch.zeros(self.batch_size[0], dtype=torch.bool)
        info = {k: torch.zeros_like(false, dtype=torch.float32) for k in INFO_KEYS}
        info.update({k: false for k in INFO_FLAGS})
        return self._pack(obs, false, false, info)

    # ---------------------------------------------------------------- EnvBase API
    def _set_seed(self, seed: int | None) -> None:
        self.rng = torch.Generator().manual_seed(int(seed) if seed is not None else 0)

    def start_poses(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` start poses: the configured one, jittered uniformly if jitter is set."""
        pos = torch.tensor(self.cfg.start_position, dtype=torch.float64).expand(count, 2).clone()
        ang = torch.full((count,), math.radians(self.cfg.start_angle_deg), dtype=torch.float64)
        if self.cfg.start_jitter_px > 0:
            pos += (torch.rand(count, 2, generator=self.rng, dtype=torch.float64) * 2 - 1) * self.cfg.start_jitter_px
        if self.cfg.start_jitter_deg > 0:
            ang += (torch.rand(count, generator=self.rng, dtype=torch.float64) * 2 - 1) * math.radians(self.cfg.start_jitter_deg)
        return pos.numpy(), ang.numpy()

    def _restart(self, index: torch.Tensor) -> None:
        """Put the worlds ``index`` at (jittered) start poses and refresh their cached state."""
        B = self.batch_size[0]
        if index.numel() == B and self.pose_repeat > 1:
            pos, ang = self.start_poses(B // self.pose_repeat)
            pos, ang = pos.repeat(self.pose_repeat, 0), ang.repeat(self.pose_repeat, 0)
        elif index.numel():
            pos, ang = self.start_poses(index.numel())
        else:
            return
        self.physics.set_pose(index.numpy(), pos, ang)
        self.steps[index] = 0
        if index.numel() == B:
            self._observe()
        else:  # only the reset worlds changed: refresh their rows of the cached state
            self._observe(index)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        B = self.batch_size[0]
        mask = torch.ones(B, dtype=torch.bool)
        if tensordict is not None:
            if "_reset" in tensordict.keys():
                mask = tensordict.get("_reset").reshape(B, -1).any(-1)
            if ("agents", "_reset") in tensordict.keys(True):
                mask = mask & tensordict.get(("agents", "_reset")).reshape(B, -1).any(-1)
        self._restart(mask.nonzero().squeeze(-1))
        return self._pack_reset(self._obs)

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
        self._restart(done.nonzero().squeeze(-1))
        key = ("agents", "observation")
        out = tensordict.exclude(key).apply(lambda x: x.masked_fill(done.view(-1, *([1] * (x.ndim - 1))), 0))
        out.set(key, torch.where(done.view(-1, 1, 1), self._obs.unsqueeze(1), tensordict.get(key)))
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        action = tensordict.get(("agents", "action"))
        if action.shape != (self.batch_size[0], self.n_agents):
            raise ValueError(f"('agents', 'action') must have shape {(self.batch_size[0], self.n_agents)}, got {tuple(action.shape)}")
        if action.dtype.is_floating_point or bool(((action < 0) | (action >= geometry.N_ACTIONS)).any()):
            bad = action[(action < 0) | (action >= geometry.N_ACTIONS)].flatten()[:5].tolist()
            raise ValueError(f"actions must be integers in 0..{geometry.N_ACTIONS - 1}, got {bad or action.dtype}")
        alpha_old, dist_old = self._alpha, self._dist  # of the current state, cached by _observe
        a = action.long()
        self.physics.step(self._dv_table[a].sum(1).numpy(), self._dw_table[a].sum(1).numpy())
        obs, dist, alpha_new, beta_new = self._observe()
        wall = torch.from_numpy(self.physics.wall_contact.copy())
        goal = torch.from_numpy(self.physics.target_contact.copy())
        terms = reward_terms(self.reward_cfg, dist_old, dist, alpha_old, alpha_new, beta_new, wall, goal)
        self.steps += 1
        terminated = goal | (wall & (self.cfg.on_wall == "end"))
        truncated = (self.steps >= self.cfg.max_steps) & ~terminated
        info = {k: terms[k].to(torch.float32) for k in INFO_KEYS}
        info.update(success=goal, wall=wall)
        return self._pack(obs, terminated, truncated, info, reward=terms["total"])

    # ---------------------------------------------------------------- exact save/restore, rendering
    def world_state(self) -> dict:
        return {"physics": self.physics.get_state(), "steps": self.steps.clone(), "rng": self.rng.get_state()}

    def load_world_state(self, state: dict) -> None:
        self.physics.set_state(state["physics"])
        self.steps.copy_(state["steps"])
        self.rng.set_state(state["rng"])

    def observe(self) -> TensorDict:
        """The current observation of every world without stepping (after ``load_world_state``)."""
        obs, *_ = self._observe()
        return self._pack_reset(obs)

    def render(self, index: int = 0, actions: torch.Tensor | None = None, size: int = 400) -> np.ndarray:
        """An RGB frame ``[size, size, 3]`` (uint8) of world ``index``; ``actions [n]`` draws the agents."""
        if not 0 <= index < self.batch_size[0]:
            raise IndexError(f"world index {index} outside 0..{self.batch_size[0] - 1}")
        return render_frame(
            self.cfg, self.physics.position[index], float(self.physics.angle[index]),
            None if actions is None else np.asarray(actions).reshape(-1), size=size,
        )
