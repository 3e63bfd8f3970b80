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
  loss and its gradients come from one of the implementations in ``updates.py`` (``algo.update``: TorchRL's
  ``DQNLoss`` with autograd, the compiled native loop, or the fused PyTorch update; ``auto`` keeps the
  faster of the last two on this machine), which this class calls through one interface.

Device (``train.device``): the networks, target networks, optimiser state, replay memory and update live on
``device``; the env's worlds stay on the CPU, so :meth:`act`, :meth:`observe` and :meth:`update` take and
return CPU tensors. The random draws (initial weights, exploration coins, replay indices) are made on the CPU
whatever the device, so a seed draws the same numbers everywhere and only float rounding differs.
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
from ..errors import BoxpushError
from . import auto_update
from .qnet import PARAM_NAMES, StackedDuelingQNet
from .replay import PerAgentSampler, SharedObservationStorage, transition
from .schema import AlgoConfig
from .updates import IMPLEMENTATIONS, DQNUpdate


class NumericalError(BoxpushError, RuntimeError):
    """A loss or Q-value became NaN or infinite."""


class IQLearners:
    """All agents of all replicas, ``group_shape = (S, n)``. Acting works on env tensordicts ``[S, n]``."""

    def __init__(
        self,
        cfg: AlgoConfig,
        group_shape: tuple[int, int],
        obs_size: int,
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
    ):
        self.cfg = cfg
        self.group_shape = tuple(group_shape)
        self.device = torch.device(device)
        # initialised on the CPU (the same weights on every device), then moved, before anything refers to them
        qnet = StackedDuelingQNet(self.group_shape, obs_size, tuple(cfg.hidden), N_ACTIONS, generator)
        self.qnet = qnet.to(self.device)
        self._build_acting()
        self.loss = self._build_loss()
        # HardUpdate copies when its counter passes the interval, i.e. on every (interval + 1)-th step():
        # interval = K - 1 makes it copy on every K-th env step (tests/test_learners.py checks the cadence).
        self.target_sync = HardUpdate(self.loss, value_network_update_interval=cfg.target_update_steps - 1)
        self.optimizer = self._build_optimizer()
        self.memory = TensorDictReplayBuffer(
            storage=SharedObservationStorage(cfg.buffer_size, device=self.device),
            sampler=self._sampler(),
            batch_size=cfg.batch_size,
        )
        self.env_steps = 0
        self.updater = self._build_update()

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

    def _build_update(self) -> DQNUpdate:
        """The implementation of ``algo.update`` (``auto``: the faster of native and fused, timed once here)."""
        kind = auto_update.resolve(self.cfg, math.prod(self.group_shape), self.qnet.obs_size, self.device)[0]
        if kind == "native" and self.device.type != "cpu":  # (the kernel would read GPU memory as host memory)
            raise ValueError(f"algo.update=native is compiled CPU code; the learners are on {self.device}")
        return IMPLEMENTATIONS[kind](self)

    @property
    def update_kind(self) -> str:
        """Which update computes the loss and its gradients (``updates.py``)."""
        return self.updater.name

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

    def target_params(self) -> dict[str, torch.Tensor]:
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
        more than the arithmetic of a small team's acting step. The greedy part is the update's
        (:meth:`DQNUpdate.greedy_actions`). Only the action is written."""
        agents = td.get("agents")
        with torch.no_grad():
            action = self.updater.greedy_actions(agents.get("observation"))
        if exploration_type() in (ExplorationType.RANDOM, None):  # as EGreedyModule: DETERMINISTIC is greedy
            explore = torch.rand(action.shape, device=action.device) < self.explore.eps
            action = torch.where(explore, torch.randint(0, N_ACTIONS, action.shape, device=action.device), action)
        agents.set("action", action)
        return td

    def observe(self, step: TensorDictBase) -> None:
        """Store one env step (``env.step`` output with ``next``), advance ε and the target counter."""
        item = transition(step)  # one item: this step of every replica
        if self.device.type != "cpu":
            item = item.to(self.device)
        slot = self.memory.extend(item)
        self.env_steps += 1
        # EGreedyModule.step() subtracts a float32 decrement each call, which drifts (ε = 0.508 instead of
        # 0.505 after 125k steps) and misses the floor's step; setting ε from the step count is exact.
        self.explore.eps.fill_(self.epsilon_at(self.env_steps))
        self.target_sync.step()
        # HardUpdate's counter restarts at 0 on the step it copies
        self.updater.stored(slot, target_copied=self.target_sync.counter == 0)

    def complete_targets(self) -> None:
        """Bring the TD targets kept in the memory up to date (the native update leaves the newest step's to
        its next call, which computes them while each network is in cache). :meth:`sample` and
        :meth:`state_dict` call this first; so must any other reader of ``memory``."""
        self.updater.complete_targets()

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
        ``[S, n]`` (detached, on the CPU)."""
        if sample is not None and self.device.type != "cpu":
            sample = sample.to(self.device)
        return self.updater.update(sample).cpu()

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
                return tree.index_select(0, replicas.to(tree.device))
            return tree

        state = self.state_dict()
        state["loss"], state["optimizer"] = cut(state["loss"]), cut(state["optimizer"])  # parameters [S, n, ...]
        storage = state["memory"]["_storage"]  # a tensordict [steps, S]: its state dict records the batch size
        if storage["initialized"]:
            storage["_storage"] = (
                TensorDict().load_state_dict(storage["_storage"], strict=False)[:, replicas].state_dict()
            )
        # a private generator: initialising the throwaway parameters must not advance the global RNG
        sub = type(self)(
            self.cfg, (len(replicas), *group[1:]), self.qnet.obs_size, generator=torch.Generator(), device=self.device
        )
        sub.load_state_dict(state)
        return sub

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.explore.load_state_dict(state["explore"])
        self.env_steps = state["env_steps"]
        self.target_sync.load_state_dict(state["target_sync"])
        self.memory.load_state_dict(state["memory"])
        storage = self.memory.storage
        if storage._storage is not None and self.device.type != "cpu":
            # an empty storage takes the saved tensors where they are (a checkpoint is read onto the CPU)
            storage._storage = storage._storage.to(self.device)
        self.updater.loaded()
