"""One DQN update of every stacked agent, with the forward and backward pass written out.

The arithmetic of TorchRL's ``DQNLoss`` (squared TD(0) error against a target network, optional double
DQN, the l2 loss averaged over each agent's minibatch and summed over agents) followed by autograd, for the
dueling networks of :class:`StackedDuelingQNet`. The gradients land in the parameters' ``.grad`` and the
optimizer steps them as usual; ``tests/test_learners.py`` checks both against a plain per-agent PyTorch
reference and against ``DQNLoss`` itself.

Why by hand: the update's matrix products run near this CPU's matmul peak when they read contiguous
``[G, batch, features]`` blocks and write into memory that is already there, but the autograd graph of
``baddbmm`` allocates every activation and gradient afresh, expands the biases, and feeds the backward
products transposed views of strided inputs. This module keeps one workspace of preallocated activations
and gradients per minibatch shape and writes every product into it (``out=``), writes the parameter
gradients straight into their ``.grad`` tensors, and skips what the loss does not need: the input gradient
of the first layer and the full ``[G, batch, 6]`` gradient of Q (only the chosen action's entry is nonzero,
so the heads' gradient is built from it directly). ``benchmarks/train_throughput.py`` measures this update
beside the autograd one.

Shapes: ``G`` networks (the flattened group, e.g. ``[S, n]``), minibatch ``B``; observations ``[G, B, obs]``,
actions ``[G, B]`` (int64), rewards ``[G, B]``, terminated flags ``[G, B]`` (bool).
"""

from __future__ import annotations

import torch

from .qnet import PARAM_NAMES, StackedDuelingQNet, dueling_forward, flat, q_from_heads


def _relu_backward_(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """``grad`` zeroed in place where the ReLU output ``out`` is 0: one pass over memory (``grad.mul_(out > 0)``
    makes a bool tensor and a float copy of it, six times slower here)."""
    return torch.ops.aten.threshold_backward.grad_input(grad, out, 0, grad_input=grad)


class FusedDQNUpdate:
    """Loss and gradients of all the networks of ``qnet`` at once, against the target parameters returned by
    ``target_params()`` (a mapping of :data:`PARAM_NAMES` to tensors shaped like ``qnet``'s)."""

    def __init__(self, qnet: StackedDuelingQNet, target_params, gamma: float, double_dqn: bool):
        self.qnet, self.target_params = qnet, target_params
        self.gamma, self.double_dqn = float(gamma), bool(double_dqn)
        self._buffers: dict[tuple, dict[str, torch.Tensor]] = {}
        self._target: dict[str, torch.Tensor] | None = None

    def target_changed(self) -> None:
        """Say that the target parameters changed (a target copy, a loaded state): the flat views and
        packed heads that :meth:`targets` keeps between copies are rebuilt on its next call."""
        self._target = None

    def _flat_target(self) -> dict[str, torch.Tensor]:
        """The target parameters as flat ``[G, ...]`` views with the heads packed side by side, kept until
        :meth:`target_changed`: the target networks change every ``target_update_steps`` env steps, and
        fetching them from TorchRL's parameter container and packing their heads at every step would cost
        a fair share of a small team's step."""
        if self._target is None:
            p = flat(self.target_params(), len(self.qnet.group_shape))
            p["w_head"], p["b_head"] = torch.cat((p["wv"], p["wa"]), -1), torch.cat((p["bv"], p["ba"]), -1)
            self._target = p
        return self._target

    def _workspace(self, part: str, G: int, B: int, dtype: torch.dtype, keep: bool = True) -> dict[str, torch.Tensor]:
        """Preallocated tensors of one ``part`` of the update (``"forward"``, ``"target"``, ``"backward"``) for
        G networks and B samples each, kept for the next call of that shape when ``keep``."""
        key = (part, G, B, dtype)
        if key in self._buffers:
            return self._buffers[key]
        h1, h2 = self.qnet.hidden
        head = 1 + self.qnet.n_actions
        device = self.qnet.w1.device
        e = lambda *shape: torch.empty(*shape, dtype=dtype, device=device)
        if part == "backward":
            ws = {
                "d_va": e(G, B, head),
                "d_h2": e(G, B, h2),
                "d_h1": e(G, B, h1),
                "d_head": e(G, h2, head),
                "d_b_head": e(G, 1, head),
            }
        else:
            ws = {
                "h1": e(G, B, h1),
                "h2": e(G, B, h2),
                "va": e(G, B, head),
                "w_head": e(G, h2, head),
                "b_head": e(G, 1, head),
            }
        if keep:
            self._buffers[key] = ws
        return ws

    def _online(self) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """The online parameters (detached) as ``{name: [*group, ...]}`` and as flat ``[G, ...]`` views."""
        params = {k: getattr(self.qnet, k).detach() for k in PARAM_NAMES}
        return params, flat(params, len(self.qnet.group_shape))

    def targets(
        self, next_x: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor, keep: bool = True
    ) -> torch.Tensor:
        """``y = r + γ (1 − terminated) Q_target(s', a*)``, a* the target's argmax (DQN) or the online
        network's (double DQN); ``[G, B]``."""
        G, B = reward.shape
        ws = self._workspace("target", G, B, next_x.dtype, keep)
        q_next = q_from_heads(dueling_forward(self._flat_target(), next_x, ws))
        if self.double_dqn:
            va = dueling_forward(self._online()[1], next_x, ws)
            v_next = q_next.gather(-1, q_from_heads(va).argmax(-1, keepdim=True)).squeeze(-1)
        else:
            v_next = q_next.amax(-1)
        return torch.addcmul(reward, (~terminated).to(reward.dtype), v_next, value=self.gamma)

    @torch.no_grad()
    def stored_targets(
        self, next_obs: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor, chunk: int = 128
    ) -> torch.Tensor:
        """DQN targets ``[m, S, n]`` of ``m`` stored steps of every replica (``next_obs`` ``[m, S, obs]``, shared
        by the replica's agents; ``reward`` ``[m, S, n]``, ``terminated`` ``[m, S]``), under every agent's target
        network.

        A DQN target depends only on the step and the target network, and the target network changes only
        every ``target_update_steps`` env steps; so the learners compute each stored step's targets when it is
        stored and again after each target copy, instead of a target forward of every minibatch. Double DQN,
        whose targets also depend on the online network, cannot be stored."""
        if self.double_dqn:
            raise ValueError("double DQN targets depend on the online network and cannot be stored")
        S, n = self.qnet.group_shape
        m, G = next_obs.shape[0], S * n
        out = torch.empty(m, S, n, dtype=reward.dtype, device=reward.device)
        for lo in range(0, m, chunk):  # chunks bound the [G, chunk, 128] activations for large groups
            hi = min(lo + chunk, m)
            x = next_obs[lo:hi].transpose(0, 1).unsqueeze(1).expand(S, n, hi - lo, next_obs.shape[-1])
            done = terminated[lo:hi].T.repeat_interleave(n, 0)  # [m, S] -> [S·n, m]
            r = reward[lo:hi].permute(1, 2, 0).reshape(G, hi - lo)  # [m, S, n] -> [S·n, m]
            # one step at a time (every env step) keeps its buffers; the chunks after a target copy do not
            y = self.targets(x.reshape(G, hi - lo, -1), r, done, keep=hi - lo == 1)
            out[lo:hi] = y.view(S, n, hi - lo).permute(2, 0, 1)
        return out

    @torch.no_grad()
    def __call__(
        self,
        x: torch.Tensor,
        action: torch.Tensor,
        y: torch.Tensor | None = None,
        next_x: torch.Tensor | None = None,
        reward: torch.Tensor | None = None,
        terminated: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Per-network mean squared TD error ``[G]``; the gradient of their sum goes into ``qnet``'s ``.grad``.

        The TD targets are ``y`` if given (from :meth:`stored_targets`), else computed from ``next_x``,
        ``reward`` and ``terminated``. Each network's parameters enter only its own term, so network g's
        gradient is that of its own minibatch-mean loss, whatever the number of networks.
        """
        G, B, _ = x.shape
        if y is None:
            y = self.targets(next_x, reward, terminated)
        _, p = self._online()
        fwd, bwd = self._workspace("forward", G, B, x.dtype), self._workspace("backward", G, B, x.dtype)
        va = dueling_forward(p, x, fwd)
        h1, h2, w_head = fwd["h1"], fwd["h2"], fwd["w_head"]
        a = va[..., 1:]
        chosen = action.unsqueeze(-1)
        q_chosen = va[..., 0] + a.gather(-1, chosen).squeeze(-1) - a.mean(-1)
        delta = q_chosen - y
        loss = delta.square().mean(-1)

        # dL/dq_chosen = 2δ/B. Q = V + A − mean(A): dV = dq, dA_j = dq·[j = a] − dq/6
        dq = delta.mul_(2.0 / B)
        d_va = bwd["d_va"]
        d_va[..., :1] = dq.unsqueeze(-1)
        d_va[..., 1:] = (dq * (-1.0 / a.shape[-1])).unsqueeze(-1)
        d_va[..., 1:].scatter_add_(-1, chosen, dq.unsqueeze(-1))
        g = flat({k: self._grad(k) for k in PARAM_NAMES}, len(self.qnet.group_shape))
        d_head, d_b_head = bwd["d_head"], bwd["d_b_head"]
        torch.bmm(h2.transpose(1, 2), d_va, out=d_head)
        torch.sum(d_va, 1, keepdim=True, out=d_b_head)
        g["wv"].copy_(d_head[..., :1])
        g["wa"].copy_(d_head[..., 1:])
        g["bv"].copy_(d_b_head[..., :1])
        g["ba"].copy_(d_b_head[..., 1:])
        d_h2 = torch.bmm(d_va, w_head.transpose(1, 2), out=bwd["d_h2"])
        _relu_backward_(d_h2, h2)
        torch.bmm(h1.transpose(1, 2), d_h2, out=g["w2"])
        torch.sum(d_h2, 1, keepdim=True, out=g["b2"])
        d_h1 = torch.bmm(d_h2, p["w2"].transpose(1, 2), out=bwd["d_h1"])
        _relu_backward_(d_h1, h1)
        torch.bmm(x.transpose(1, 2), d_h1, out=g["w1"])  # the input's own gradient is never needed
        torch.sum(d_h1, 1, keepdim=True, out=g["b1"])
        return loss

    def _grad(self, name: str) -> torch.Tensor:
        """The parameter's ``.grad``, allocated once and then overwritten in place by every update."""
        p = getattr(self.qnet, name)
        if p.grad is None or p.grad.shape != p.shape:
            p.grad = torch.empty_like(p)
        return p.grad
