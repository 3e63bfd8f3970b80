"""Two sources of the native kernel against each other: the bare update of each, in interleaved rounds.

For changes to ``boxpush/learners/dqn_kernel.c``: each source is built with the flags ``native.py`` uses for
the chosen build (``--isa``, default the one this CPU uses), loaded side by side into one process, and
called on the same networks and a fixed minibatch (forward, backward, Adam; no env, no replay), together
with the fused PyTorch update as a yardstick. Each is timed in ``--rounds`` interleaved rounds and its best
round is reported (this VM drifts by 10-30 % within seconds).

Usage, e.g. today's kernel against the one of an earlier commit::

    git show e0a4701:boxpush/learners/dqn_kernel.c > /tmp/old_kernel.c
    python benchmarks/kernel_ab.py /tmp/old_kernel.c boxpush/learners/dqn_kernel.c --configs 8x16 8x32
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import tempfile
import time
from pathlib import Path

import torch

from boxpush.env import EnvConfig
from boxpush.learners import native
from boxpush.learners.iql import IQLearners
from boxpush.learners.optim import fused_adam_step
from boxpush.learners.schema import IQLConfig

OBS = EnvConfig().obs_size  # the paper's 76 inputs


def build(source: Path, isa: str, folder: Path):
    """The kernel of ``source`` built as ``native.py`` builds ``isa``; its update function."""
    out = folder / f"{len(list(folder.iterdir()))}-{source.stem}.so"
    flags = [*native.COMMON_FLAGS, *native.ISAS[isa][0]]
    done = subprocess.run(
        [native._compiler() or "cc", *flags, "-o", str(out), str(source), "-lm"], capture_output=True, text=True
    )
    if done.returncode:
        raise SystemExit(f"{source} does not build: {done.stderr.strip()}")
    lib = ctypes.CDLL(str(out))
    fn = lib.boxpush_dqn_update
    fn.restype = ctypes.c_int
    if hasattr(lib, "boxpush_dqn_args_layout"):  # today's entry: one struct of named arguments
        fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(native.UpdateArgs)]
        return fn
    # a kernel from before the struct (e0a4701's, say): the same arguments, positional
    fn.argtypes = (
        [ctypes.c_int] * 7
        + [native._P8] * 4
        + [ctypes.c_void_p] * 5
        + [native._P8]
        + [ctypes.c_void_p] * 7
        + [ctypes.c_float] * 5
    )

    def positional(g_lo, g_hi, args_ref):
        a = args_ref._obj
        return fn(
            g_lo,
            g_hi,
            a.B,
            a.O,
            a.H1,
            a.H2,
            a.A,
            a.params,
            a.exp_avg,
            a.exp_avg_sq,
            a.grad_out,
            a.obs,
            a.rows,
            a.action,
            a.target,
            a.cells,
            a.tparams,
            a.new_obs,
            a.new_row,
            a.new_cell,
            a.new_reward,
            a.new_discount,
            a.act_q,
            a.loss,
            a.beta1,
            a.beta2,
            a.eps,
            a.step_size,
            a.bias_correction2_sqrt,
        )

    return positional


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sources", nargs="+", type=Path, help="kernel sources (C files with boxpush_dqn_update)")
    ap.add_argument("--configs", nargs="+", default=["8x16", "8x32"], help="n_agents x n_seeds")
    ap.add_argument(
        "--isa", default=None, help=f"the build's flags (one of {', '.join(native.isas())}; default: this CPU's)"
    )
    ap.add_argument("--rounds", type=int, default=6, help="interleaved rounds; the best counts")
    ap.add_argument("--seconds", type=float, default=0.4, help="timed seconds per source and round")
    args = ap.parse_args()
    isa = args.isa or native.default_isa()
    if isa not in native.isas():
        raise SystemExit(f"--isa {isa}: this CPU runs {', '.join(native.isas())}")
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)  # as training does
    print(native.machine_summary())
    print(f"bare update, ms per update of all networks (best of {args.rounds} interleaved rounds), {isa} flags")
    with tempfile.TemporaryDirectory() as tmp:
        kernels = {f"{i}: {s}": build(s, isa, Path(tmp)) for i, s in enumerate(args.sources)}
        print("| n | S | " + " | ".join(kernels) + " | fused (PyTorch) |")
        print("|---:|---:|" + "---:|" * (len(kernels) + 1))
        for spec in args.configs:
            n, S = (int(v) for v in spec.split("x"))
            torch.manual_seed(0)
            learners = IQLearners(IQLConfig(update="fused"), (S, n), OBS)
            update = native.NativeDQNUpdate(learners.qnet, learners.optimizer, isa=isa)
            G, B = S * n, learners.cfg.batch_size
            x, action, y = torch.randn(G, B, OBS), torch.randint(0, 6, (G, B)), torch.randn(G, B)
            rows = torch.arange(G * B).view(G, B)

            def with_kernel(fn):
                def call():
                    update.fn = fn
                    update(x, rows, action, y)

                return call

            def fused():
                learners.updater.fused(x, action, y=y)
                fused_adam_step(learners.optimizer)

            calls = {name: with_kernel(fn) for name, fn in kernels.items()} | {"fused": fused}
            best = dict.fromkeys(calls, float("inf"))
            for _ in range(args.rounds):
                for name, call in calls.items():
                    call()
                    count, t0 = 0, time.perf_counter()
                    while time.perf_counter() - t0 < args.seconds or count < 2:
                        call()
                        count += 1
                    best[name] = min(best[name], (time.perf_counter() - t0) / count)
            print(f"| {n} | {S} | " + " | ".join(f"{best[k] * 1e3:.2f}" for k in calls) + " |", flush=True)


if __name__ == "__main__":
    main()
