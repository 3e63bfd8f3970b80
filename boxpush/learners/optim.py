"""One step of ``torch.optim.Adam(fused=True)`` without its per-call bookkeeping.

``Adam.step`` spends a sizeable share of the update's Adam time (docs/benchmarks.md) on work that does not change between the learners' steps: grouping tensors by device and dtype, checking the
state, converting scalars, profiler hooks. :func:`fused_adam_step` calls the same fused kernel that
``Adam.step`` ends in, on the optimizer's own state (moments and step counts stay in ``optimizer.state``,
so checkpoints and ``load_state_dict`` are unchanged), and gives the same numbers bit for bit
(``tests/test_learners.py``). Anything it does not cover (no state yet, AMSGrad, weight decay, a
parameter without a gradient, a tensor learning rate or betas, step hooks, a GradScaler) goes through
``optimizer.step()``. (It does not count calls for a learning-rate scheduler's order check; the learners
use none.)
"""

from __future__ import annotations

import torch


def _hooked(optimizer: torch.optim.Optimizer) -> bool:
    """Step hooks (the optimizer's or global ones) or a GradScaler's state, which only ``step()`` honours."""
    from torch.optim import optimizer as base

    return bool(
        optimizer._optimizer_step_pre_hooks
        or optimizer._optimizer_step_post_hooks
        or base._global_optimizer_pre_hooks
        or base._global_optimizer_post_hooks
        or getattr(optimizer, "grad_scale", None) is not None
        or getattr(optimizer, "found_inf", None) is not None
    )


def fused_adam_step(optimizer: torch.optim.Adam) -> None:
    (group,) = optimizer.param_groups if len(optimizer.param_groups) == 1 else (None,)
    plain = (
        group is not None
        and not _hooked(optimizer)
        and group.get("fused")
        and not group["amsgrad"]
        and not group["maximize"]
        and group["weight_decay"] == 0
        and not group.get("capturable")
        and not group.get("differentiable")
        and not group.get("decoupled_weight_decay")
        and all(isinstance(v, float) for v in (group["lr"], *group["betas"]))
    )
    params = group["params"] if plain else []
    states = [optimizer.state.get(p) for p in params]
    if not plain or any(not s or p.grad is None for p, s in zip(params, states)):
        optimizer.step()
        return
    steps = [s["step"] for s in states]
    torch._foreach_add_(steps, 1)  # as Adam does, before the kernel, which reads the new count
    beta1, beta2 = group["betas"]
    torch._fused_adam_(
        params,
        [p.grad for p in params],
        [s["exp_avg"] for s in states],
        [s["exp_avg_sq"] for s in states],
        [],
        steps,
        lr=group["lr"],
        beta1=beta1,
        beta2=beta2,
        weight_decay=0.0,
        eps=group["eps"],
        amsgrad=False,
        maximize=False,
    )
