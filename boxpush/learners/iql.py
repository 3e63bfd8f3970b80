"""Independent Q-learning (paper §3, Table 2) assembled from TorchRL parts, for S replicas × n agents.

Pipeline of one learner group (all agents of all replicas at once, no loop over either):

* acting:  ``TensorDictModule(qnet)`` → ``QValueModule`` (greedy) → ``EGreedyModule`` (ε 1.0 → 0.01 linear
  over ``eps_steps`` env steps; its coin is drawn per agent and per world, so every agent explores alone),
  the ``policy``; ``act`` takes the same actions from the same random draws without its tensordict chain;
* memory:  a ``TensorDictReplayBuffer`` of ``buffer_size`` env steps, each stored once per replica (the
  agents of a replica share observation and reward; ``replay.py``); ``PerAgentSampler`` draws the 32 time
  indices of each agent of each replica independently and uniformly, so every agent learns from its own
  uniformly sampled replay memory, exactly as if it were alone;
* learning: the squared TD(0) error against a target network (γ, optional double DQN), Adam, and
  ``HardUpdate`` copying the online into the target network every ``target_update_steps`` env steps. The
  loss and its gradients come from ``native.py`` (one compiled C loop over the networks: forward,
  backward and Adam of each while it is in cache, ``algo.update=native``), from :class:`FusedDQNUpdate`
  (forward and backward written out in PyTorch operators for all stacked networks, ``algo.update=fused``)
  or from TorchRL's ``DQNLoss`` and autograd (``algo.update=autograd``, the reference the others are
  tested against); all give the same numbers up to float rounding, and ``auto`` picks native where its
  kernel builds. The native and fused updates read the TD targets from the memory, where they are
  computed when a step is stored (by the next native update, inside its loop) and again after each target
  copy (double DQN computes them per update).
"""

from __future__ import annotations

import math
from copy import copy

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Categorical, TensorDictReplayBuffer
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import DQNLoss, HardUpdate, ValueEstimators

from ..env.geometry import N_ACTIONS
from . import auto_update, native
from .dqn_update import FusedDQNUpdate
from .optim import fused_adam_step
from .qnet import PARAM_NAMES, StackedDuelingQNet
from .replay import PerAgentSampler, SharedObservationStorage, transition
from .schema import AlgoConfig, IQLConfig


class NumericalError(RuntimeError):
    """A loss or Q-value became NaN or infinite."""


class IQLearners:
    """All agents of all replicas, ``group_shape = (S, n)``. Acting works on env tensordicts ``[S, n]``."""

    def __init__(
        self, cfg: AlgoConfig, group_shape: tuple[int, int], obs_size: int, generator: torch.Generator | None = None
    ):
        self.cfg = cfg
        self.group_shape = tuple(group_shape)
        self.qnet = StackedDuelingQNet(self.group_shape, obs_size, tuple(cfg.hidden), N_ACTIONS, generator)
        self._build_acting()
        self.loss = self._build_loss()
        # HardUpdate copies when its counter passes the interval, i.e. on every (interval + 1)-th step():
        # interval = K - 1 makes it copy on every K-th env step (tests/test_learners.py checks the cadence).
        self.target_sync = HardUpdate(self.loss, value_network_update_interval=cfg.target_update_steps - 1)
        self.optimizer = self._build_optimizer()
        self.memory = TensorDictReplayBuffer(
            storage=SharedObservationStorage(cfg.buffer_size),
            sampler=self._sampler(),
            batch_size=cfg.batch_size,
        )
        # which update computes the loss and its gradients: "native", "fused" or "autograd"
        self.update_kind = (
            auto_update.resolve(cfg, math.prod(group_shape), obs_size)[0]
            if isinstance(cfg, IQLConfig)
            else getattr(cfg, "update", "autograd")
        )
        fused = self.update_kind in ("fused", "native")
        # FusedDQNUpdate also computes the TD targets the native update reads
        self.fused = FusedDQNUpdate(self.qnet, self._target_params, cfg.gamma, cfg.double_dqn) if fused else None
        self.native = native.NativeDQNUpdate(self.qnet, self.optimizer) if self.update_kind == "native" else None
        # the fused and native updates read each stored step's TD targets from the memory (FusedDQNUpdate.stored_targets)
        self.stores_targets = fused and not cfg.double_dqn
        self._pending_target = None  # the slot whose targets the next native update computes first
        self._act_q = None  # (next observations [S, obs], their Q-values [S, n, actions]) from the last native update
        self.env_steps = 0

    def _build_optimizer(self) -> torch.optim.Optimizer:
        """Adam (fused: one kernel over all parameters; the native update steps its state in place)."""
        return torch.optim.Adam(self.loss.parameters(), lr=self.cfg.lr, fused=True)

    def _build_acting(self) -> None:
        """Greedy and ε-greedy acting of every agent on its own network (shared by every algorithm here:
        execution is decentralised)."""
        cfg = self.cfg
        agents = lambda k: ("agents", k)
        self.greedy = TensorDictSequential(
            TensorDictModule(self.qnet, in_keys=[agents("observation")], out_keys=[agents("action_value")]),
            QValueModule(
                action_value_key=agents("action_value"),
                out_keys=[agents("action"), agents("action_value"), agents("chosen_action_value")],
                action_space="categorical",
            ),
        )
        self.explore = EGreedyModule(
            spec=Categorical(N_ACTIONS),
            action_key=agents("action"),
            eps_init=cfg.eps_init,
            eps_end=cfg.eps_end,
            annealing_num_steps=cfg.eps_steps,
        )
        self.policy = TensorDictSequential(self.greedy, self.explore)

    def _build_loss(self) -> DQNLoss:
        cfg = self.cfg
        value_net = TensorDictSequential(
            TensorDictModule(self.qnet, in_keys=["observation"], out_keys=["action_value"]),
            QValueModule(action_space="categorical"),
        )
        # reduction="none" + our own reduce (see update): each agent's gradient is that of its own mean loss.
        loss = DQNLoss(
            value_net,
            loss_function="l2",
            delay_value=True,
            double_dqn=cfg.double_dqn,
            action_space="categorical",
            reduction="none",
        )
        loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
        return loss

    def _sampler(self) -> PerAgentSampler:
        return PerAgentSampler(self.group_shape)

    def _target_params(self) -> dict[str, torch.Tensor]:
        target = self.loss.target_value_network_params  # HardUpdate copies into these in place
        return {k: target.get(("module", "0", "module", k)) for k in PARAM_NAMES}

    @property
    def epsilon(self) -> float:
        return float(self.explore.eps)

    def epsilon_at(self, step: int) -> float:
        """The linear schedule, in closed form."""
        c = self.cfg
        return max(c.eps_end, c.eps_init - (c.eps_init - c.eps_end) * step / c.eps_steps)

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """ε-greedy actions into ``("agents", "action")`` of an env tensordict ``[S, ...]``.

        The actions of ``self.policy`` (TorchRL's ``QValueModule`` then ``EGreedyModule``), drawn from the same
        random numbers in the same order (one coin per agent, then a random action per agent), so a seed gives
        the same run either way (tested); computed without the modules' tensordict bookkeeping, which cost
        0.3 ms of a 0.8 ms acting step at n = 8, S = 16. With the native update, the greedy part comes from
        the Q-values that update computed for the newest step's next observation when ``td`` holds exactly
        those observations (no episode restarted since), else from the compiled forward: the same numbers
        (the same kernel on the same inputs), without reading every network's weights once more (1.0 →
        0.2 ms per step). Only the action is written."""
        agents = td.get("agents")
        cached, self._act_q = self._act_q, None
        with torch.no_grad():
            obs = agents.get("observation")
            if (
                cached is not None
                and obs.shape[:-1] == self.group_shape
                and torch.equal(obs, cached[0].unsqueeze(1).expand_as(obs))
            ):
                # the last native update computed these Q-values (same networks, same observations, same
                # kernel): no episode restarted since
                action = cached[1].argmax(-1)
            elif (
                self.native is not None and obs.shape[:-1] == self.group_shape
            ):  # the compiled forward, network by network
                G = self.qnet.n_groups
                q = native.dueling_q(
                    self.qnet.params(), self.qnet.architecture(), obs.contiguous(), torch.arange(G).view(G, 1)
                )
                action = q.view(*obs.shape[:-1], -1).argmax(-1)
            else:
                action = self.qnet(obs).argmax(-1)
        if exploration_type() in (ExplorationType.RANDOM, None):  # as EGreedyModule: DETERMINISTIC is greedy
            explore = torch.rand(action.shape, device=action.device) < self.explore.eps
            action = torch.where(explore, torch.randint(0, N_ACTIONS, action.shape, device=action.device), action)
        agents.set("action", action)
        return td

    def observe(self, step: TensorDictBase) -> None:
        """Store one env step (``env.step`` output with ``next``), advance ε and the target counter."""
        slot = self.memory.extend(transition(step).unsqueeze(0))  # one item: this step of every replica
        self.env_steps += 1
        # EGreedyModule.step() subtracts a float32 decrement each call, which drifts (ε = 0.508 instead of
        # 0.505 after 125k steps) and misses the floor's step; setting ε from the step count is exact.
        self.explore.eps.fill_(self.epsilon_at(self.env_steps))
        self.target_sync.step()
        if self.fused is not None and self.target_sync.counter == 0:
            self.fused.target_changed()
        if self.stores_targets:
            # HardUpdate's counter restarts at 0 on the step it copies: then every stored target is stale
            if self.target_sync.counter == 0:
                self.store_targets(slice(None))
            elif self.native is not None and self.ready():
                self.complete_targets()  # (a step whose update did not come)
                self._pending_target = slot  # the native update computes it first, while each network is in cache
            else:
                self.store_targets(slot)

    def complete_targets(self) -> None:
        """Compute the newest step's TD targets now if the native update has not yet: with
        ``algo.update=native`` they stay NaN in the memory from :meth:`observe` to the next :meth:`update`,
        which computes them network by network while each is in cache. :meth:`sample` and
        :meth:`state_dict` call this first; so must any other reader of ``memory``."""
        if self._pending_target is not None:
            slot, self._pending_target = self._pending_target, None
            self.store_targets(slot)

    def store_targets(self, slots) -> None:
        """(Re)compute the TD targets of the stored steps ``slots`` with the current target networks."""
        if isinstance(slots, slice):
            self._pending_target = None
        store = self.memory.storage._storage  # [steps, S]
        if isinstance(slots, slice):
            slots = torch.arange(len(self.memory))
        nxt = store.get("next")
        next_obs, reward, terminated = (
            nxt.get("observation")[slots],
            nxt.get("reward")[slots],
            nxt.get("terminated")[slots],
        )
        if self.native is None:
            y = self.fused.stored_targets(next_obs, reward, terminated)
        else:  # FusedDQNUpdate.stored_targets' numbers from the compiled forward of the target networks
            S, n = self.group_shape
            m = next_obs.shape[0]
            rows = (
                (torch.arange(m).view(1, 1, m) * S + torch.arange(S).view(S, 1, 1))
                .expand(S, n, m)
                .reshape(S * n, m)
                .contiguous()
            )
            q = native.dueling_q(self._target_params(), self.qnet.architecture(), next_obs.contiguous(), rows)
            v_next = q.amax(-1).view(S, n, m).permute(2, 0, 1)  # [m, S, n]
            y = torch.addcmul(reward, (~terminated).to(reward.dtype).unsqueeze(-1), v_next, value=self.cfg.gamma)
        store.get("target")[slots] = y

    def ready(self) -> bool:
        return len(self.memory) >= self.cfg.learning_starts

    def sample(self, keys=SharedObservationStorage.KEYS) -> TensorDictBase:
        """A minibatch of every agent, ``[S, n, batch]`` (each cell drawn independently), holding ``keys``."""
        self.complete_targets()
        storage = self.memory.storage
        index, _ = self.memory.sampler.sample(storage, self.cfg.batch_size)
        return storage.gather(index, keys)

    def update(self, sample: TensorDictBase | None = None) -> torch.Tensor:
        """One gradient step of every agent (on ``sample``, default a fresh draw); returns the per-agent loss
        ``[S, n]`` (detached)."""
        self._act_q = None  # the networks change
        if self.native is not None:
            return self._native_update(sample)
        if sample is None:
            sample = self.sample(
                ("observation", "action", "target") if self.stores_targets else SharedObservationStorage.KEYS
            )
        if self.update_kind == "fused":
            G, B = self.qnet.n_groups, sample.batch_size[-1]
            x, action = sample.get("observation").view(G, B, -1), sample.get("action").view(G, B)
            if self.stores_targets:
                per_agent = self.fused(x, action, y=sample.get("target").view(G, B))
            else:
                per_agent = self.fused(x, action, **self._next(sample))
            per_agent = per_agent.view(self.group_shape)
        else:
            per_agent = self.autograd_loss(sample)
            self.optimizer.zero_grad(set_to_none=True)
            # Sum (not mean) over agents and replicas: agent k's parameters only enter its own term, so its
            # gradient is exactly that of its own minibatch-mean loss, whatever S and n are.
            per_agent.sum().backward()
        fused_adam_step(self.optimizer)
        return per_agent.detach()

    def _next(self, sample: TensorDictBase) -> dict[str, torch.Tensor]:
        """A sample's next observations, rewards and flags as ``FusedDQNUpdate`` takes them, ``[G, B, ...]``."""
        G, B = self.qnet.n_groups, sample.batch_size[-1]
        nxt = sample.get("next")
        return {
            "next_x": nxt.get("observation").view(G, B, -1),
            "reward": nxt.get("reward").view(G, B),
            "terminated": nxt.get("terminated").view(G, B),
        }

    def _native_update(self, sample: TensorDictBase | None) -> torch.Tensor:
        """The native update reads a fresh draw (the same draws as :meth:`sample`) from the memory in place:
        observations by row, stored targets by cell, after computing the newest step's targets if
        :meth:`observe` left them to it. A given ``sample`` is read from its own tensors."""
        G = self.qnet.n_groups
        if sample is not None:
            self.complete_targets()
            B = sample.batch_size[-1]
            y = sample.get("target").reshape(G, B) if self.stores_targets else self.fused.targets(**self._next(sample))
            return self.native(
                sample.get("observation").contiguous(),
                torch.arange(G * B).view(G, B),
                sample.get("action").reshape(G, B).contiguous(),
                y.contiguous(),
            ).view(self.group_shape)
        storage = self.memory.storage
        index, _ = self.memory.sampler.sample(storage, self.cfg.batch_size)  # [S, n, B]
        store = storage._storage  # [steps, S]
        S, n, B = index.shape
        replica, agent = torch.arange(S).view(S, 1, 1), torch.arange(n).view(1, n, 1)
        rows = index * S + replica  # into the memory's [steps · S] observations
        cells = (rows * n + agent).view(G, B)  # into its [steps · S · n] actions and targets
        action = store.get("action").view(-1).index_select(0, cells.view(-1)).view(G, B)
        rows = rows.view(G, B)
        if not self.stores_targets:  # double DQN: targets from this draw's next steps
            nxt = storage.gather(index, (("next", "observation"), ("next", "reward"), ("next", "terminated")))
            y = self.fused.targets(**self._next(nxt))
            return self.native(store.get("observation"), rows, action, y.contiguous()).view(self.group_shape)
        newest = None
        if self._pending_target is not None:
            slot = torch.as_tensor(self._pending_target).reshape(-1)
            if slot.numel() != 1:  # (one env step is one slot; anything else goes the general way)
                self.complete_targets()
            else:
                t = int(slot)
                nxt = store.get("next")
                new_row = t * S + torch.arange(S).repeat_interleave(n)  # network (r, k) reads replica r's row
                not_done = (~nxt.get("terminated")[t]).to(torch.float32).repeat_interleave(n)
                newest = {
                    "params": self._target_params(),
                    "obs": nxt.get("observation"),
                    "row": new_row,
                    "cell": t * S * n + torch.arange(S * n),
                    "reward": nxt.get("reward")[t].reshape(-1),  # [S, n]: network (r, k)'s own
                    "discount": self.cfg.gamma * not_done,
                }
        act_q = None if newest is None else torch.empty(G, N_ACTIONS, dtype=torch.float32)
        loss = self.native(
            store.get("observation"), rows, action, store.get("target"), cells=cells, newest=newest, act_q=act_q
        )
        self._pending_target = None  # (only now: a call that fails leaves them to complete_targets)
        if act_q is not None:  # for the next act, unless an episode restarts first (act compares the observations)
            self._act_q = nxt.get("observation")[t].clone(), act_q.view(*self.group_shape, N_ACTIONS)
        return loss.view(self.group_shape)

    def autograd_loss(self, sample: TensorDictBase) -> torch.Tensor:
        """Per-agent mean loss ``[S, n]`` from TorchRL's ``DQNLoss``, with its autograd graph."""
        td = sample.permute(2, 0, 1).contiguous()  # DQNLoss reads [batch, S, n], rewards and flags [..., 1]
        nxt = td.get("next")
        for key in ("reward", "done", "terminated"):
            nxt.set(key, nxt.get(key).unsqueeze(-1))
        return self.loss(td)["loss"].mean(0)

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict:
        self.complete_targets()
        return {
            "loss": self.loss.state_dict(),  # online and target parameters
            "optimizer": self.optimizer.state_dict(),
            "explore": self.explore.state_dict(),  # ε
            "env_steps": self.env_steps,
            "target_sync": self.target_sync.state_dict(),  # its step counter
            "memory": self.memory.state_dict(),
        }

    def subset(self, replicas: torch.Tensor) -> IQLearners:
        """New learners of the replicas ``replicas`` (a 1-D index, in that order): their online and target
        networks, Adam moments, replay memories, and the shared ε and target counters; how the trainer
        retires finished replicas. The result continues exactly as these replicas would have, except for
        the random draws (exploration coins, replay indices), whose shapes shrink with the group."""
        replicas = torch.as_tensor(replicas, dtype=torch.int64).reshape(-1)
        group = self.group_shape

        # every parameter and Adam moment is stacked replica-first ([S, n, ...] networks, [S, ...] mixers); the
        # other tensors of these state dicts are scalars (Adam's step count, the estimator's gamma)
        def cut(tree):
            if isinstance(tree, dict):
                out = copy(tree)  # keeps the type and attributes, such as a state dict's _metadata
                for k, v in tree.items():
                    out[k] = cut(v)
                return out
            if isinstance(tree, torch.Tensor) and tree.ndim and tree.shape[0] == group[0]:
                return tree.index_select(0, replicas)
            return tree

        state = self.state_dict()
        state["loss"], state["optimizer"] = cut(state["loss"]), cut(state["optimizer"])  # parameters [S, n, ...]
        storage = state["memory"]["_storage"]  # a tensordict [steps, S]: its state dict records the batch size
        if storage["initialized"]:
            storage["_storage"] = (
                TensorDict().load_state_dict(storage["_storage"], strict=False)[:, replicas].state_dict()
            )
        # a private generator: initialising the throwaway parameters must not advance the global RNG
        sub = type(self)(self.cfg, (len(replicas), *group[1:]), self.qnet.obs_size, generator=torch.Generator())
        sub.load_state_dict(state)
        return sub

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.explore.load_state_dict(state["explore"])
        self.env_steps = state["env_steps"]
        self._pending_target = self._act_q = None  # (state_dict completed the targets it saved)
        self.target_sync.load_state_dict(state["target_sync"])
        if self.fused is not None:
            self.fused.target_changed()
        storage = state["memory"]["_storage"]
        if storage["initialized"] and storage["_storage"]["next.reward"].ndim == 2:
            # a checkpoint from before per-agent rewards: the team reward [steps, S], every agent's
            storage = _team_reward_per_agent(storage, self.group_shape[1])
            state = {**state, "memory": {**state["memory"], "_storage": storage}}
        per_agent = storage["initialized"] and storage["_storage"]["observation"].ndim == 4
        if per_agent:  # a checkpoint from before the memory stored one copy per replica
            state = {
                **state,
                "memory": {**state["memory"], "_storage": {**storage, "_storage": _per_replica(storage["_storage"])}},
            }
        self.memory.load_state_dict(state["memory"])
        if per_agent and self.stores_targets:
            self.store_targets(slice(None))


def _per_replica(per_agent_storage: dict) -> dict:
    """The state of a replay storage ``[steps, S, n]`` written when every agent kept its own copy of the
    shared observation, reward and flags (before ``replay.py``), as the per-replica storage ``[steps, S]``;
    the TD targets are left NaN for the learners to compute."""
    old = TensorDict().load_state_dict(per_agent_storage, strict=False)
    first = lambda key: old.get(key)[:, :, 0]
    nxt = {key: first(("next", key)) for key in ("observation", "done", "terminated")}
    for key in ("done", "terminated"):
        nxt[key] = nxt[key].squeeze(-1)
    nxt["reward"] = old.get(("next", "reward")).squeeze(-1)  # [steps, S, n]: each agent's
    action = old.get("action")
    new = TensorDict(
        {
            "observation": first("observation"),
            "action": action,
            "target": torch.full(action.shape, float("nan")),
            "next": nxt,
        },
        batch_size=action.shape[:2],
    )
    if "index" in old.keys():
        new.set("index", first("index"))
    return new.state_dict()


def _team_reward_per_agent(storage: dict, n: int) -> dict:
    """A replay storage's state whose reward ``[steps, S]`` is the team's (written before the memory kept a
    reward per agent) with that reward repeated for the ``n`` agents, ``[steps, S, n]``."""
    inner = copy(storage["_storage"])  # (a state dict: flat keys, and metadata to keep)
    reward = inner["next.reward"]
    inner["next.reward"] = reward.unsqueeze(-1).expand(*reward.shape, n).clone()
    return {**storage, "_storage": inner}
