"""Independent Q-learning (paper §3, Table 2) assembled from TorchRL parts, for S replicas × n agents.

Pipeline of one learner group (all agents of all replicas at once, no loop over either):

* acting:  ``TensorDictModule(qnet)`` → ``QValueModule`` (greedy) → ``EGreedyModule`` (ε 1.0 → 0.01 linear
  over ``eps_steps`` env steps; its coin is drawn per agent and per world, so every agent explores alone);
* memory:  a ``TensorDictReplayBuffer`` over a ``LazyTensorStorage`` of ``buffer_size`` items, one item per
  env step holding the transition of every agent of every replica (``[S, n]``); :class:`PerAgentSampler`
  draws the 32 time indices of each agent of each replica independently and uniformly, so every agent
  learns from its own uniformly sampled replay memory, exactly as if it were alone;
* learning: ``DQNLoss`` (squared TD error, γ, target network, optional double DQN) with a TD(0) target,
  Adam, and ``HardUpdate`` copying the online into the target network every ``target_update_steps`` env steps.
"""

from __future__ import annotations

from copy import copy
from dataclasses import dataclass, field

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Categorical, LazyTensorStorage, RandomSampler, TensorDictReplayBuffer
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import DQNLoss, HardUpdate, ValueEstimators

from ..env.geometry import N_ACTIONS
from ..env.schema import require
from .qnet import StackedDuelingQNet


@dataclass
class AlgoConfig:
    hidden: list = field(default_factory=lambda: [64, 128])
    gamma: float = 0.99
    lr: float = 1e-3
    buffer_size: int = 1000
    batch_size: int = 32
    learning_starts: int = 32
    eps_init: float = 1.0
    eps_end: float = 0.01
    eps_steps: int = 250_000
    target_update_steps: int = 200
    double_dqn: bool = False

    def __post_init__(self) -> None:
        require(len(self.hidden) == 2 and all(int(h) >= 1 for h in self.hidden),
                f"algo.hidden must be two positive layer widths, got {list(self.hidden)}")
        self.hidden = [int(h) for h in self.hidden]
        require(0 <= self.gamma <= 1, f"algo.gamma must be in [0, 1], got {self.gamma}")
        require(self.lr > 0, f"algo.lr must be positive, got {self.lr}")
        require(self.buffer_size >= 1, f"algo.buffer_size must be >= 1, got {self.buffer_size}")
        require(self.batch_size >= 1, f"algo.batch_size must be >= 1, got {self.batch_size}")
        require(self.batch_size <= self.buffer_size,
                f"algo.batch_size ({self.batch_size}) must not exceed algo.buffer_size ({self.buffer_size})")
        require(self.batch_size <= self.learning_starts <= self.buffer_size,
                f"algo.learning_starts ({self.learning_starts}) must lie in [batch_size, buffer_size] = [{self.batch_size}, {self.buffer_size}]")
        for key in ("eps_init", "eps_end"):
            require(0 <= getattr(self, key) <= 1, f"algo.{key} must be in [0, 1], got {getattr(self, key)}")
        require(self.eps_end <= self.eps_init, f"algo.eps_end ({self.eps_end}) must not exceed algo.eps_init ({self.eps_init})")
        require(self.eps_steps >= 1, f"algo.eps_steps must be >= 1, got {self.eps_steps}")
        require(self.target_update_steps >= 1, f"algo.target_update_steps must be >= 1, got {self.target_update_steps}")


class NumericalError(RuntimeError):
    """A loss or Q-value became NaN or infinite."""


class PerAgentSampler(RandomSampler):
    """Uniform sampling with an independent time index for every ``[replica, agent]`` cell.

    The storage holds items of batch shape ``group_shape``; a sample of ``batch_size`` is
    ``[batch_size, *group_shape]``, cell ``[:, r, k]`` drawn uniformly from the stored steps, independently
    of every other cell (torchrl's RandomSampler would draw one time index shared by all cells).
    """

    def __init__(self, group_shape: tuple[int, ...]):
        super().__init__()
        self.group_shape = tuple(group_shape)
        self._cells = torch.meshgrid(*(torch.arange(g) for g in self.group_shape), indexing="ij")

    def sample(self, storage, batch_size: int):
        if len(storage) == 0:
            raise RuntimeError("cannot sample from an empty replay memory")
        t = torch.randint(len(storage), (batch_size, *self.group_shape))
        return (t, *(c.expand_as(t) for c in self._cells)), {}


class PerAgentStorage(LazyTensorStorage):
    """A ``LazyTensorStorage`` that serves :class:`PerAgentSampler`'s index ``(t, r, k)`` with one
    ``index_select`` per leaf over the flattened ``[steps · S · n]`` rows.

    The base class indexes ``x[t, r, k]`` (advanced indexing, ``aten::index``), about 5× slower at this
    size: 3.4 vs 0.7 ms per leaf for a 32 × 8 group on one core. The values are the same (tested).
    """

    def get(self, index):
        if not (isinstance(index, tuple) and self.initialized and len(index) == self._storage.batch_dims
                and all(isinstance(i, torch.Tensor) and i.shape == index[0].shape for i in index)):
            return super().get(index)  # any index but PerAgentSampler's
        t, *cells = index
        group = self._storage.batch_size[1:]
        flat = t * group.numel()
        for c, stride in zip(cells, torch.empty(group).stride()):
            flat = flat + c * stride
        flat = flat.reshape(-1)
        rows = self._storage.batch_size.numel()
        return self._storage.apply(
            lambda x: x.reshape(rows, *x.shape[1 + len(group):]).index_select(0, flat).reshape(*t.shape, *x.shape[1 + len(group):]),
            batch_size=t.shape,
        )


def transition(step: TensorDictBase) -> TensorDict:
    """The replay item of one env step: flat per-agent keys, batch ``[B, n]``."""
    nxt = step.get("next")
    agents, next_agents = step.get("agents"), nxt.get("agents")
    return TensorDict(
        {
            "observation": agents.get("observation"),
            "action": agents.get("action"),
            "next": {
                "observation": next_agents.get("observation"),
                "reward": next_agents.get("reward"),
                "done": next_agents.get("done"),
                "terminated": next_agents.get("terminated"),
            },
        },
        batch_size=agents.batch_size,
    )


class IQLearners:
    """All agents of all replicas, ``group_shape = (S, n)``. Acting works on env tensordicts ``[S, n]``."""

    def __init__(self, cfg: AlgoConfig, group_shape: tuple[int, int], obs_size: int,
                 generator: torch.Generator | None = None):
        self.cfg = cfg
        self.group_shape = tuple(group_shape)
        self.qnet = StackedDuelingQNet(self.group_shape, obs_size, tuple(cfg.hidden), N_ACTIONS, generator)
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
            spec=Categorical(N_ACTIONS), action_key=agents("action"),
            eps_init=cfg.eps_init, eps_end=cfg.eps_end, annealing_num_steps=cfg.eps_steps,
        )
        self.policy = TensorDictSequential(self.greedy, self.explore)
        value_net = TensorDictSequential(
            TensorDictModule(self.qnet, in_keys=["observation"], out_keys=["action_value"]),
            QValueModule(action_space="categorical"),
        )
        # reduction="none" + our own reduce (see update): each agent's gradient is that of its own mean loss.
        self.loss = DQNLoss(value_net, loss_function="l2", delay_value=True, double_dqn=cfg.double_dqn,
                            action_space="categorical", reduction="none")
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
        # HardUpdate copies when its counter passes the interval, i.e. on every (interval + 1)-th step():
        # interval = K - 1 makes it copy on every K-th env step (tests/test_learners.py checks the cadence).
        self.target_sync = HardUpdate(self.loss, value_network_update_interval=cfg.target_update_steps - 1)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr, fused=True)
        self.memory = TensorDictReplayBuffer(
            storage=PerAgentStorage(cfg.buffer_size), sampler=PerAgentSampler(self.group_shape),
            batch_size=cfg.batch_size,
        )

        self.env_steps = 0

    @property
    def epsilon(self) -> float:
        return float(self.explore.eps)

    def epsilon_at(self, step: int) -> float:
        """The linear schedule, in closed form."""
        c = self.cfg
        return max(c.eps_end, c.eps_init - (c.eps_init - c.eps_end) * step / c.eps_steps)

    def act(self, td: TensorDictBase) -> TensorDictBase:
        """ε-greedy actions into ``("agents", "action")`` of an env tensordict ``[S, ...]``."""
        with torch.no_grad():
            return self.policy(td)

    def observe(self, step: TensorDictBase) -> None:
        """Store one env step (``env.step`` output with ``next``), advance ε and the target counter."""
        self.memory.extend(transition(step).unsqueeze(0))
        self.env_steps += 1
        # EGreedyModule.step() subtracts a float32 decrement each call, which drifts (ε = 0.508 instead of
        # 0.505 after 125k steps) and misses the floor's step; setting ε from the step count is exact.
        self.explore.eps.fill_(self.epsilon_at(self.env_steps))
        self.target_sync.step()

    def ready(self) -> bool:
        return len(self.memory) >= self.cfg.learning_starts

    def update(self) -> torch.Tensor:
        """One gradient step of every agent; returns the per-agent loss ``[S, n]`` (detached)."""
        sample = self.memory.sample()
        per_sample = self.loss(sample)["loss"]  # [batch, S, n]
        per_agent = per_sample.mean(0)
        # Sum (not mean) over agents and replicas: agent k's parameters only enter its own term, so its
        # gradient is exactly that of its own minibatch-mean loss, whatever S and n are.
        self.optimizer.zero_grad(set_to_none=True)
        per_agent.sum().backward()
        self.optimizer.step()
        return per_agent.detach()

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict:
        return {
            "loss": self.loss.state_dict(),  # online and target parameters
            "optimizer": self.optimizer.state_dict(),
            "explore": self.explore.state_dict(),  # ε
            "env_steps": self.env_steps,
            "target_sync": self.target_sync.state_dict(),  # its step counter
            "memory": self.memory.state_dict(),
        }

    def subset(self, replicas: torch.Tensor) -> "IQLearners":
        """New learners of the replicas ``replicas`` (a 1-D index, in that order): their online and target
        networks, Adam moments, replay memories, and the shared ε and target counters; how the trainer
        retires finished replicas. The result continues exactly as these replicas would have, except for
        the random draws (exploration coins, replay indices), whose shapes shrink with the group."""
        replicas = torch.as_tensor(replicas, dtype=torch.int64).reshape(-1)
        group = self.group_shape

        def cut(tree):  # every tensor of a state dict whose leading dims are the group's, cut to the replicas
            if isinstance(tree, dict):
                out = copy(tree)  # keeps the type and attributes, such as a state dict's _metadata
                for k, v in tree.items():
                    out[k] = cut(v)
                return out
            if isinstance(tree, torch.Tensor) and tuple(tree.shape[: len(group)]) == group:
                return tree.index_select(0, replicas)
            return tree

        state = self.state_dict()
        state["loss"], state["optimizer"] = cut(state["loss"]), cut(state["optimizer"])  # parameters [S, n, ...]
        storage = state["memory"]["_storage"]  # a tensordict [steps, S, n]: its state dict records the batch size
        if storage["initialized"]:
            storage["_storage"] = TensorDict().load_state_dict(storage["_storage"], strict=False)[:, replicas].state_dict()
        # a private generator: initialising the throwaway parameters must not advance the global RNG
        sub = IQLearners(self.cfg, (len(replicas), *group[1:]), self.qnet.obs_size, generator=torch.Generator())
        sub.load_state_dict(state)
        return sub

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.explore.load_state_dict(state["explore"])
        self.env_steps = state["env_steps"]
        self.target_sync.load_state_dict(state["target_sync"])
        self.memory.load_state_dict(state["memory"])


def greedy_actions(qnet: StackedDuelingQNet, obs: torch.Tensor) -> torch.Tensor:
    """Greedy actions ``[B, n]`` for observations ``[B, n, obs]`` where B = E × (replicas), replica-minor.

    World b is served by replica ``b % R``: E test worlds per replica share that replica's networks.
    """
    R = qnet.group_shape[0]
    B, n = obs.shape[:2]
    if B % R:
        raise ValueError(f"{B} worlds cannot be split evenly over {R} replicas")
    with torch.no_grad():
        q = qnet(obs.reshape(B // R, R, n, obs.shape[-1]))
    return q.argmax(-1).reshape(B, n)
