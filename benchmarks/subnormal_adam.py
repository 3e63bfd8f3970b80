"""How much subnormal floats slow the optimizer step, and what ``train.flush_denormal`` buys back.

Adam's moments of a parameter whose gradient is (almost) always zero decay geometrically (β1 = 0.9,
β2 = 0.999 per step) and pass through the subnormal range (below 1.2e-38) on their way to 0; gradients
of 1e-19 and less square to subnormals at once. On x86 CPUs every arithmetic operation on a subnormal
operand takes a slow microcode path. This script fills a share of one fused-Adam state of the size of an
8-agent x 8-replica group (1.1 M parameters) with subnormals and times ``optimizer.step()`` with and
without flushing them to zero (FTZ/DAZ), interleaved.

Usage: ``python benchmarks/subnormal_adam.py [--share 0 0.01 0.08 1] [--steps 30]``
"""

from __future__ import annotations

import argparse
import time

import torch

from boxpush.learners.native import machine_summary


def step_ms(share: float, flush: bool, steps: int, numel: int) -> float:
    torch.set_flush_denormal(False)  # build the state with real subnormals in it
    gen = torch.Generator().manual_seed(0)
    p = torch.nn.Parameter(torch.randn(numel, generator=gen) * 0.1)
    opt = torch.optim.Adam([p], lr=1e-3, fused=True)
    p.grad = torch.randn(numel, generator=gen) * 1e-3
    opt.step()
    tiny = torch.rand(numel, generator=gen) < share
    for key in ("exp_avg", "exp_avg_sq"):
        opt.state[p][key][tiny] = 1e-39
    p.grad[tiny] = 0.0  # the parameters whose gradient is zero: their moments keep decaying
    torch.set_flush_denormal(flush)
    t = time.perf_counter()
    for _ in range(steps):
        opt.step()
    return (time.perf_counter() - t) / steps * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--share", type=float, nargs="+", default=[0.0, 0.01, 0.08, 1.0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--numel", type=int, default=1_100_000)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(machine_summary())
    print(f"fused Adam, {args.numel:,} parameters, one thread, ms per step (two interleaved rounds)")
    print("| subnormal share | IEEE subnormals | flushed to 0 | ratio |")
    print("|---:|---:|---:|---:|")
    for share in args.share:
        ieee = min(step_ms(share, False, args.steps, args.numel) for _ in range(2))
        ftz = min(step_ms(share, True, args.steps, args.numel) for _ in range(2))
        print(f"| {share:.0%} | {ieee:.2f} | {ftz:.2f} | {ieee / ftz:.1f}x |")


if __name__ == "__main__":
    main()
