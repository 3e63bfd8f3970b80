"""IQL's DQN update behind one small interface (``algo.update``), with its three implementations.

:class:`~boxpush.learners.iql.IQLearners` calls only :class:`DQNUpdate`'s methods and never asks which
implementation it holds; each implementation owns its TD targets and caches:

* ``greedy_actions(obs)``: every agent's greedy action for the env's observations ``[S, n, obs]``;
* ``stored(slot, target_copied)``: an env step was stored at memory slot ``slot`` (and the target networks
  were copied on that step, when ``target_copied``);
* ``complete_targets()``: every TD target kept in the memory is current from here on (whoever reads or saves
  the memory calls it first);
* ``loaded()``: the learners' networks, target networks and memory were replaced (a checkpoint, whose
  memory holds its TD targets as they were saved);
* ``update(sample=None)``: one gradient step and Adam step of every agent, on ``sample`` (``[S, n, batch]``,
  as :meth:`IQLearners.sample` draws it) or on a fresh draw from the memory; returns the per-agent loss
  ``[S, n]``, detached.

The implementations give the same numbers up to float32 rounding (tests/test_learners.py):

* :class:`AutogradUpdate` (``autograd``): TorchRL's ``DQNLoss`` and autograd, the reference;
* :class:`NativeUpdate` (``native``): one compiled C loop over the networks (``native.py``);
* :class:`FusedUpdate` (``fused``): the forward and backward written out in PyTorch operators for all stacked
  networks (``dqn_update.py``). Kept beside the two for machines where the kernel does not build (no C
  compiler, layer widths it does not serve), where the training loop with the reference is markedly slower
  (docs/design.md gives the numbers), and because ``auto`` (``auto_update.py``) keeps whichever of native
  and fused is faster on the machine.

The fused and native updates keep each stored step's TD targets in the memory (a DQN target depends only on
the step and the target network): computed when the step is stored and again after each target copy;
double DQN, whose targets depend on the online network, computes them per update instead.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from tensordict import TensorDictBase

from ..env.geometry import N_ACTIONS
from . import native
from .dqn_update import FusedDQNUpdate
from .optim import fused_adam_step
from .replay import SharedObservationStorage

if TYPE_CHECKING:
    from .iql import IQLearners


class DQNUpdate:
    """The interface, with what every implementation shares: acting from the online networks' forward and no
    targets kept in the memory."""

    name = ""
    stores_targets = False  # whether the memory's "target" entries are kept current by this update

    def __init__(self, learners: IQLearners):
        self.learners = learners

    def greedy_actions(self, obs: torch.Tensor) -> torch.Tensor:
        """Every agent's greedy action, on the observations' device (the networks may be on another)."""
        return self.learners.qnet(obs.to(self.learners.device)).argmax(-1).to(obs.device)

    def stored(self, slot, target_copied: bool) -> None:
        pass

    def complete_targets(self) -> None:
        pass

    def loaded(self) -> None:
        pass

    def update(self, sample: TensorDictBase | None = None) -> torch.Tensor:
        raise NotImplementedError


def next_of(sample: TensorDictBase, G: int, B: int) -> dict[str, torch.Tensor]:
    """A sample's next observations, rewards and flags as :class:`FusedDQNUpdate` takes them, ``[G, B, ...]``."""
    nxt = sample.get("next")
    return {
        "next_x": nxt.get("observation").view(G, B, -1),
        "reward": nxt.get("reward").view(G, B),
        "terminated": nxt.get("terminated").view(G, B),
    }


class AutogradUpdate(DQNUpdate):
    """TorchRL's ``DQNLoss`` (``learners.loss``) and autograd: the reference the others are tested against."""

    name = "autograd"

    def loss(self, sample: TensorDictBase) -> torch.Tensor:
        """Per-agent mean loss ``[S, n]`` with its autograd graph."""
        td = sample.permute(2, 0, 1).contiguous()  # DQNLoss reads [batch, S, n], rewards and flags [..., 1]
        nxt = td.get("next")
        for key in ("reward", "done", "terminated"):
            nxt.set(key, nxt.get(key).unsqueeze(-1))
        return self.learners.loss(td)["loss"].mean(0)

    def update(self, sample: TensorDictBase | None = None) -> torch.Tensor:
        learners = self.learners
        if sample is None:
            sample = learners.sample(SharedObservationStorage.KEYS)
        per_agent = self.loss(sample)
        learners.optimizer.zero_grad(set_to_none=True)
        # Sum (not mean) over agents and replicas: agent k's parameters only enter its own term, so its
        # gradient is exactly that of its own minibatch-mean loss, whatever S and n are.
        per_agent.sum().backward()
        fused_adam_step(learners.optimizer)
        return per_agent.detach()


class FusedUpdate(DQNUpdate):
    """:class:`FusedDQNUpdate` (``self.fused``) on the stored TD targets, then fused Adam."""

    name = "fused"

    def __init__(self, learners: IQLearners):
        super().__init__(learners)
        cfg = learners.cfg
        self.fused = FusedDQNUpdate(learners.qnet, learners.target_params, cfg.gamma, cfg.double_dqn)
        self.stores_targets = not cfg.double_dqn

    def stored(self, slot, target_copied: bool) -> None:
        if target_copied:
            self.fused.target_changed()
        if self.stores_targets:
            # after a target copy every stored target is stale
            self.store_targets(slice(None) if target_copied else slot)

    def loaded(self) -> None:
        self.fused.target_changed()

    def store_targets(self, slots) -> None:
        """(Re)compute the TD targets of the stored steps ``slots`` (a slice: every stored step) with the
        current target networks."""
        memory = self.learners.memory
        store = memory.storage._storage  # [steps, S]
        if isinstance(slots, slice):
            slots = torch.arange(len(memory))
        nxt = store.get("next")
        store.get("target")[slots] = self._targets(
            nxt.get("observation")[slots], nxt.get("reward")[slots], nxt.get("terminated")[slots]
        )

    def _targets(self, next_obs: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """The targets ``[m, S, n]`` of ``m`` stored steps (``next_obs`` ``[m, S, obs]``, ``reward`` ``[m, S, n]``,
        ``terminated`` ``[m, S]``)."""
        return self.fused.stored_targets(next_obs, reward, terminated)

    def update(self, sample: TensorDictBase | None = None) -> torch.Tensor:
        learners = self.learners
        if sample is None:
            sample = learners.sample(
                ("observation", "action", "target") if self.stores_targets else SharedObservationStorage.KEYS
            )
        G, B = learners.qnet.n_groups, sample.batch_size[-1]
        x, action = sample.get("observation").view(G, B, -1), sample.get("action").view(G, B)
        if self.stores_targets:
            per_agent = self.fused(x, action, y=sample.get("target").view(G, B))
        else:
            per_agent = self.fused(x, action, **next_of(sample, G, B))
        fused_adam_step(learners.optimizer)
        return per_agent.view(learners.group_shape).detach()


class NativeUpdate(FusedUpdate):
    """The compiled loop (``self.kernel``): forward, backward and Adam of each network while it is in cache.

    Two things it does inside that loop: the newest stored step's TD targets (:meth:`stored` leaves them to
    the next update, which computes them network by network first) and the Q-values of that step's next
    observation after each network's step, which the next :meth:`greedy_actions` reads when no episode has
    restarted since (so acting makes no second pass over every network's weights)."""

    name = "native"

    def __init__(self, learners: IQLearners):
        super().__init__(learners)
        self.kernel = native.NativeDQNUpdate(learners.qnet, learners.optimizer)
        self.pending = None  # the memory slot whose targets the next update computes first
        self.act_q = None  # (next observations [S, obs], their Q-values [S, n, actions]) from the last update

    def greedy_actions(self, obs: torch.Tensor) -> torch.Tensor:
        learners = self.learners
        cached, self.act_q = self.act_q, None
        if obs.shape[:-1] != learners.group_shape:
            return super().greedy_actions(obs)
        if cached is not None and torch.equal(obs, cached[0].unsqueeze(1).expand_as(obs)):
            # the last update computed these Q-values (same networks, same observations, same kernel)
            return cached[1].argmax(-1)
        qnet = learners.qnet
        G = qnet.n_groups
        q = native.dueling_q(qnet.params(), qnet.architecture(), obs.contiguous(), torch.arange(G).view(G, 1))
        return q.view(*obs.shape[:-1], -1).argmax(-1)

    def stored(self, slot, target_copied: bool) -> None:
        if target_copied or not self.stores_targets or not self.learners.ready():
            super().stored(slot, target_copied)
        else:
            self.complete_targets()  # (a step whose update did not come)
            self.pending = slot

    def complete_targets(self) -> None:
        if self.pending is not None:
            slot, self.pending = self.pending, None
            self.store_targets(slot)

    def loaded(self) -> None:
        self.pending = self.act_q = None  # (the saved state had its targets completed)
        super().loaded()

    def store_targets(self, slots) -> None:
        if isinstance(slots, slice):
            self.pending = None
        super().store_targets(slots)

    def _targets(self, next_obs: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """:meth:`FusedUpdate._targets`' numbers from the compiled forward of the target networks."""
        learners = self.learners
        S, n = learners.group_shape
        m = next_obs.shape[0]
        rows = (
            (torch.arange(m).view(1, 1, m) * S + torch.arange(S).view(S, 1, 1)).expand(S, n, m).reshape(S * n, m)
        ).contiguous()
        q = native.dueling_q(learners.target_params(), learners.qnet.architecture(), next_obs.contiguous(), rows)
        v_next = q.amax(-1).view(S, n, m).permute(2, 0, 1)  # [m, S, n]
        return torch.addcmul(reward, (~terminated).to(reward.dtype).unsqueeze(-1), v_next, value=learners.cfg.gamma)

    def update(self, sample: TensorDictBase | None = None) -> torch.Tensor:
        """A fresh draw (the same draws as :meth:`IQLearners.sample`) is read from the memory in place:
        observations by row, stored targets by cell. A given ``sample`` is read from its own tensors."""
        self.act_q = None  # the networks change
        learners = self.learners
        G = learners.qnet.n_groups
        if sample is not None:
            self.complete_targets()
            B = sample.batch_size[-1]
            y = (
                sample.get("target").reshape(G, B)
                if self.stores_targets
                else self.fused.targets(**next_of(sample, G, B))
            )
            return self.kernel(
                sample.get("observation").contiguous(),
                torch.arange(G * B).view(G, B),
                sample.get("action").reshape(G, B).contiguous(),
                y.contiguous(),
            ).view(learners.group_shape)
        storage = learners.memory.storage
        index, _ = learners.memory.sampler.sample(storage, learners.cfg.batch_size)  # [S, n, B]
        store = storage._storage  # [steps, S]
        S, n, B = index.shape
        replica, agent = torch.arange(S).view(S, 1, 1), torch.arange(n).view(1, n, 1)
        rows = index * S + replica  # into the memory's [steps · S] observations
        cells = (rows * n + agent).view(G, B)  # into its [steps · S · n] actions and targets
        action = store.get("action").view(-1).index_select(0, cells.view(-1)).view(G, B)
        rows = rows.view(G, B)
        if not self.stores_targets:  # double DQN: targets from this draw's next steps
            nxt = storage.gather(index, (("next", "observation"), ("next", "reward"), ("next", "terminated")))
            y = self.fused.targets(**next_of(nxt, G, B))
            return self.kernel(store.get("observation"), rows, action, y.contiguous()).view(learners.group_shape)
        newest = None
        if self.pending is not None:
            slot = torch.as_tensor(self.pending).reshape(-1)
            if slot.numel() != 1:  # (one env step is one slot; anything else goes the general way)
                self.complete_targets()
            else:
                t = int(slot)
                nxt = store.get("next")
                not_done = (~nxt.get("terminated")[t]).to(torch.float32).repeat_interleave(n)
                newest = {
                    "params": learners.target_params(),
                    "obs": nxt.get("observation"),
                    "row": t * S + torch.arange(S).repeat_interleave(n),  # network (r, k) reads replica r's row
                    "cell": t * S * n + torch.arange(S * n),
                    "reward": nxt.get("reward")[t].reshape(-1),  # [S, n]: network (r, k)'s own
                    "discount": learners.cfg.gamma * not_done,
                }
        act_q = None if newest is None else torch.empty(G, N_ACTIONS, dtype=torch.float32)
        loss = self.kernel(
            store.get("observation"), rows, action, store.get("target"), cells=cells, newest=newest, act_q=act_q
        )
        self.pending = None  # (only now: a call that fails leaves them to complete_targets)
        if act_q is not None:  # for the next acting step, unless an episode restarts first (compared there)
            self.act_q = nxt.get("observation")[t].clone(), act_q.view(*learners.group_shape, N_ACTIONS)
        return loss.view(learners.group_shape)


IMPLEMENTATIONS: dict[str, type[DQNUpdate]] = {u.name: u for u in (NativeUpdate, FusedUpdate, AutogradUpdate)}
