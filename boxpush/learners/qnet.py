"""The dueling Q-network of every agent of every seed replica, as one module with stacked parameters.

Each agent owns a dueling DQN (paper Table 2: (75, 64, 128, 6)): obs → 64 → 128 (ReLU), then a value head
V(1) and an advantage head A(6), Q = V + A − mean(A) (Wang et al. 2016). The parameters of all agents of
all replicas are stacked along a *group* shape, e.g. ``[S, n]``: parameter ``w1`` has shape
``[S, n, obs, 64]``, so agent k of replica r is ``w1[r, k]`` and nothing else.

Why not ``MultiAgentNetBase`` + ``torch.vmap``: the forward here is three or four batched matmuls over the
flattened group (``torch.baddbmm``; from 16 rows on, the V and A heads side by side in one), which is what
vmap lowers ``nn.Linear`` to anyway, without vmap's per-call tracing overhead and without the meta-device
copies of ``MultiAgentNetBase``; ``benchmarks/train_throughput.py`` measures TorchRL's ``MultiAgentMLP``
beside it.
Eight parameter tensors serve any number of agents and replicas, which also keeps Adam's per-tensor
overhead constant. :func:`dueling_forward` is the one definition of the forward, shared with the training
update (``dqn_update.py``).

Input ``[..., *group, obs]`` → output ``[..., *group, 6]``: every leading dim is a batch dim shared by all
groups (a minibatch, or several test worlds per replica).

:meth:`StackedDuelingQNet.from_params` is the one way to rebuild networks from saved parameters (the
trainer's final snapshot, a final-networks file, a transfer team), and ``greedy.greedy_actions`` the greedy
policy of evaluation, transfer and figures. Training's policy is TorchRL's ``QValueModule`` and
``EGreedyModule`` (``iql.py``), whose greedy action is the same argmax (tested); neither evaluation nor
training's ``act`` goes through them, because their tensordict bookkeeping made a transfer cell's forward
1.1-1.6x slower and an acting step at n = 8, S = 16 1.5x slower. Where the native kernel builds
(``native.py``), ``greedy_actions`` and training's ``act`` compute the same forward with it, one network
at a time (1.4-1.8x for evaluation's batches).
"""

from __future__ import annotations

import math

import torch
from torch import nn

PARAM_NAMES = ("w1", "b1", "w2", "b2", "wv", "bv", "wa", "ba")


def flat(params: dict[str, torch.Tensor], group_dims: int) -> dict[str, torch.Tensor]:
    """Parameters ``[*group, in, out]`` viewed as ``[G, in, out]`` (biases ``[G, 1, out]``)."""
    return {k: v.reshape(-1, *v.shape[group_dims:]) for k, v in params.items()}


def dueling_forward(
    p: dict[str, torch.Tensor], x: torch.Tensor, out: dict[str, torch.Tensor] | None = None
) -> torch.Tensor:
    """``[V | A]`` ``[G, N, 1 + actions]`` of observations ``x`` ``[G, N, obs]`` under flat parameters ``p``.

    ``out`` optionally holds preallocated ``h1``, ``h2``, ``va``, ``w_head``, ``b_head`` to write into (the
    training update keeps the post-ReLU activations ``h1``, ``h2`` for its backward pass). Differentiable
    when ``out`` is None. With ``out``, ``p`` may hold the packed heads ``w_head`` ``[G, h2, 1 + actions]``
    and ``b_head``, which are then used instead of packing ``wv``, ``wa``, ``bv``, ``ba`` again.
    """
    if out is None:
        # in-place ReLU on the fresh matmul outputs: autograd keeps only the result, one pass less over memory
        h = torch.relu_(torch.baddbmm(p["b1"], x, p["w1"]))
        h = torch.relu_(torch.baddbmm(p["b2"], h, p["w2"]))
        if x.shape[1] < 16:
            # a few rows (acting: one): the products read only the weights, and packing the heads would copy them
            # first, which costs more than it saves; from a minibatch on, one 7-wide product is cheaper
            return torch.cat((torch.baddbmm(p["bv"], h, p["wv"]), torch.baddbmm(p["ba"], h, p["wa"])), -1)
        # V and A side by side: one product with a 7-wide output instead of a 1-wide and a 6-wide one
        return torch.baddbmm(torch.cat((p["bv"], p["ba"]), -1), h, torch.cat((p["wv"], p["wa"]), -1))
    torch.baddbmm(p["b1"], x, p["w1"], out=out["h1"]).relu_()
    torch.baddbmm(p["b2"], out["h1"], p["w2"], out=out["h2"]).relu_()
    if "w_head" in p:  # the heads already side by side (networks that do not change between calls)
        w_head, b_head = p["w_head"], p["b_head"]
    else:
        w_head = torch.cat((p["wv"], p["wa"]), -1, out=out["w_head"])
        b_head = torch.cat((p["bv"], p["ba"]), -1, out=out["b_head"])
    return torch.baddbmm(b_head, out["h2"], w_head, out=out["va"])


def q_from_heads(va: torch.Tensor) -> torch.Tensor:
    """Q = V + A − mean(A) (Wang et al. 2016) from ``[V | A]``."""
    a = va[..., 1:]
    return va[..., :1] + a - a.mean(-1, keepdim=True)


class StackedDuelingQNet(nn.Module):
    def __init__(
        self,
        group_shape: tuple[int, ...],
        obs_size: int,
        hidden: tuple[int, int] = (64, 128),
        n_actions: int = 6,
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.group_shape = tuple(int(g) for g in group_shape)
        self.obs_size, self.hidden, self.n_actions = int(obs_size), tuple(int(h) for h in hidden), int(n_actions)
        sizes = {
            "1": (obs_size, hidden[0]),
            "2": (hidden[0], hidden[1]),
            "v": (hidden[1], 1),
            "a": (hidden[1], n_actions),
        }
        for tag, (fan_in, fan_out) in sizes.items():
            # nn.Linear's default init, U(±1/sqrt(fan_in)) for weights and biases, drawn independently per agent
            bound = 1.0 / math.sqrt(fan_in)
            w = (torch.rand(*self.group_shape, fan_in, fan_out, generator=generator) * 2 - 1) * bound
            b = (torch.rand(*self.group_shape, 1, fan_out, generator=generator) * 2 - 1) * bound
            setattr(self, f"w{tag}", nn.Parameter(w))
            setattr(self, f"b{tag}", nn.Parameter(b))

    @property
    def n_groups(self) -> int:
        return math.prod(self.group_shape)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        g = len(self.group_shape)
        if tuple(obs.shape[-1 - g : -1]) != self.group_shape or obs.shape[-1] != self.obs_size:
            raise ValueError(
                f"expected observations [..., {', '.join(map(str, self.group_shape))}, {self.obs_size}], got {tuple(obs.shape)}"
            )
        lead = obs.shape[: -1 - g]
        x = obs.reshape(-1, self.n_groups, self.obs_size).transpose(0, 1)  # [G, N, obs]
        q = q_from_heads(dueling_forward(flat(self.params(), g), x))
        return q.transpose(0, 1).reshape(*lead, *self.group_shape, self.n_actions)

    def params(self) -> dict[str, torch.Tensor]:
        return {k: getattr(self, k) for k in PARAM_NAMES}

    @classmethod
    def from_params(
        cls, params: dict[str, torch.Tensor], architecture: dict, index: tuple[torch.Tensor, ...] | None = None
    ) -> StackedDuelingQNet:
        """A network holding copies of saved parameters ``params`` (name → ``[*group, ...]``, as
        :meth:`params`, a checkpoint or a final-networks file holds them) of ``architecture`` (as
        :meth:`architecture` returns it). With ``index`` (advanced indexing into the group dims, e.g.
        ``(replica[:, None], agents)``) only the agents it picks, its shape becoming the group: how trained
        agents are moved into teams of another size or mix."""
        if index is not None:
            params = {k: params[k][index] for k in PARAM_NAMES}
        group = tuple(params["w1"].shape[:-2])
        # the meta device gives the parameter shapes without drawing an initialisation that would be
        # overwritten (and would advance the global RNG)
        with torch.device("meta"):
            net = cls(group, architecture["obs_size"], tuple(architecture["hidden"]), architecture["n_actions"])
        for k in PARAM_NAMES:
            if params[k].shape != getattr(net, k).shape:
                raise ValueError(
                    f"parameter {k} has shape {tuple(params[k].shape)}, the architecture "
                    f"{architecture} needs {tuple(getattr(net, k).shape)}"
                )
            setattr(net, k, nn.Parameter(params[k].detach().clone()))
        return net

    def architecture(self) -> dict:
        return {"obs_size": self.obs_size, "hidden": list(self.hidden), "n_actions": self.n_actions}
