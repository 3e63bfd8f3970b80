"""Replay memory of S replicas × n agents, stored once per replica and sampled independently per agent.

Every agent of a replica sees the same observation (the env's contract), so one env step of a replica is
stored once: its observation and next observation ``[obs]``, terminated and done flags, and per agent its
action and reward ``[n]`` (the reward is the team's, repeated, unless ``reward.credit`` gives each agent its
own). That is n times less memory and memory traffic than one copy per agent (at S = 32, n = 8: about 23 MB
instead of 160 MB), and nothing is lost: what agent k replays at time t is exactly the transition it
experienced.

Sampling: :class:`PerAgentSampler` draws the ``batch`` time indices of every ``[replica, agent]`` cell
independently and uniformly (TorchRL's ``RandomSampler`` would draw one index shared by all cells), so each
agent learns from its own uniformly sampled memory, as if alone. :class:`SharedObservationStorage` (a
TorchRL ``LazyTensorStorage``: same extend, cursor, state dict) gathers them with one ``index_select`` per
key into the layout the update reads: ``[S, n, batch, ...]``, contiguous, so ``[S·n, batch, obs]`` is a
free view.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, RandomSampler


def transition(step: TensorDictBase) -> TensorDict:
    """The replay item of one env step (``env.step`` output with ``next``): one entry of the memory, ``[1, B]``
    (this step of every world; built with the leading 1 rather than unsqueezed: about half the cost).

    The observation and flags are those of agent 0, which every agent shares; the reward is each agent's
    ``[1, B, n]``. ``target`` holds each agent's TD target once the learners have computed it (NaN until then).
    """
    nxt = step.get("next")
    agents, next_agents = step.get("agents"), nxt.get("agents")
    action = agents.get("action")
    B = action.shape[0]
    return TensorDict(
        {
            "observation": agents.get("observation")[None, :, 0],
            "action": action[None],
            "target": torch.full((1, *action.shape), float("nan")),
            "next": {
                "observation": next_agents.get("observation")[None, :, 0],
                "reward": next_agents.get("reward")[None, ..., 0],
                "done": next_agents.get("done")[None, :, 0, 0],
                "terminated": next_agents.get("terminated")[None, :, 0, 0],
            },
        },
        batch_size=[1, B],
    )


class PerAgentSampler(RandomSampler):
    """Uniform sampling with an independent time index for every ``[replica, agent]`` cell.

    Returns the index ``t`` ``[S, n, batch]``: cell ``[r, k]`` draws its ``batch`` indices uniformly from
    the stored steps, independently of every other cell. (The draw is made as ``[batch, S, n]`` and
    transposed, the order the earlier per-agent memory drew in, so a seed gives the same minibatches.)
    """

    def __init__(self, group_shape: tuple[int, int]):
        super().__init__()
        self.group_shape = tuple(group_shape)

    def sample(self, storage, batch_size: int):
        if len(storage) == 0:
            raise RuntimeError("cannot sample from an empty replay memory")
        t = torch.randint(len(storage), (batch_size, *self.group_shape))
        return t.permute(1, 2, 0).contiguous(), {}


class JointSampler(RandomSampler):
    """Uniform sampling of whole team transitions: the ``batch`` time indices ``[S, batch]`` of each replica,
    shared by its agents (what a joint value such as VDN's or QMIX's learns from). Drawn as ``[batch, S]``
    and transposed, so with one agent it draws what :class:`PerAgentSampler` draws."""

    def __init__(self, n_replicas: int):
        super().__init__()
        self.n_replicas = int(n_replicas)

    def sample(self, storage, batch_size: int):
        if len(storage) == 0:
            raise RuntimeError("cannot sample from an empty replay memory")
        return torch.randint(len(storage), (batch_size, self.n_replicas)).T.contiguous(), {}


class SharedObservationStorage(LazyTensorStorage):
    """A ``LazyTensorStorage`` of per-replica items ``[steps, S]`` that serves :class:`PerAgentSampler`'s
    index ``t`` ``[S, n, batch]`` as a tensordict ``[S, n, batch]``: ``observation`` and
    ``("next", "observation")`` ``[S, n, batch, obs]``, ``action`` and ``target`` ``[S, n, batch]``, reward and flags
    ``[S, n, batch]``. Any other index goes to the base class (items ``[..., S]``)."""

    KEYS = (
        "observation",
        "action",
        "target",
        ("next", "observation"),
        ("next", "reward"),
        ("next", "done"),
        ("next", "terminated"),
    )
    PER_AGENT = ("action", "target", ("next", "reward"))  # stored [steps, S, n]; the others once per replica

    def set(self, cursor, data, *, set_cursor: bool = True):
        """``LazyTensorStorage.set``, with the write of an initialised storage done leaf by leaf. The replay
        buffer writes one item per env step; the base class's generic write (lists, lazy stacks, locked
        shared storages, key filtering, tensordict validation) cost more than stepping the physics
        (docs/benchmarks.md, "Small teams"). Anything but a plain tensordict whose every key is stored goes to the base
        class."""
        if not (self.initialized and type(data) is TensorDict and self._storage_keys is None):
            return super().set(cursor, data, set_cursor=set_cursor)
        targets = [(self._storage.get(k, None), v) for k, v in data.items(include_nested=True, leaves_only=True)]
        if any(t is None for t, _ in targets):
            return super().set(cursor, data, set_cursor=set_cursor)
        if set_cursor:
            self._set_last_cursor(cursor)
            self._get_new_len(data, cursor)
        for target, value in targets:
            target[cursor] = value

    def get(self, index):
        if not (isinstance(index, torch.Tensor) and index.ndim == 3 and self.initialized):
            return super().get(index)
        return self.gather(index)

    def gather(self, index: torch.Tensor, keys=KEYS) -> TensorDict:
        """The minibatch ``[S, n, batch]`` of :class:`PerAgentSampler`'s index, holding only ``keys`` (an update
        with stored targets reads three of the seven)."""
        store = self._storage  # [steps, S]
        steps, S = store.batch_size
        _, n, batch = index.shape
        index = index.to(store.device)  # (drawn on the CPU whatever the memory's device)
        on = store.device
        rows = (index * S + torch.arange(S, device=on).view(S, 1, 1)).reshape(-1)  # into [steps · S]
        cells = rows * n + torch.arange(n, device=on).view(1, n, 1).expand(S, n, batch).reshape(-1)  # [steps · S · n]
        out = TensorDict(batch_size=[S, n, batch])
        for key in keys:
            x = store.get(key)
            if key in self.PER_AGENT:
                out.set(key, x.reshape(-1).index_select(0, cells).reshape(S, n, batch))
            else:
                out.set(
                    key, x.reshape(steps * S, *x.shape[2:]).index_select(0, rows).reshape(S, n, batch, *x.shape[2:])
                )
        return out

    def gather_steps(self, index: torch.Tensor, keys=KEYS) -> TensorDict:
        """The stored steps of :class:`JointSampler`'s index ``[S, batch]`` as a tensordict ``[S, batch]``
        holding ``keys`` (observations ``[S, batch, obs]``, actions and rewards ``[S, batch, n]``)."""
        store = self._storage  # [steps, S]
        steps, S = store.batch_size
        index = index.to(store.device)
        rows = (index * S + torch.arange(S, device=store.device).view(S, 1)).reshape(-1)  # into [steps · S]
        out = TensorDict(batch_size=index.shape)
        for key in keys:
            x = store.get(key)
            out.set(key, x.reshape(steps * S, *x.shape[2:]).index_select(0, rows).reshape(*index.shape, *x.shape[2:]))
        return out
