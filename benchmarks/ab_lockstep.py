"""The training loop of two checkouts of boxpush in lockstep: which is faster, with an interval.

``ab_checkouts.sh`` runs each checkout's whole benchmark in turn, a few seconds each; this VM's speed drifts
by 10-30 % over such spans, so seven rounds of it could neither show nor rule out a 5 % difference
(docs/benchmarks.md). Here each checkout's loop is built once, in a worker process of its own (its checkout
first on ``PYTHONPATH``, its own ``benchmarks/train_throughput.py``'s ``training_step``), and the workers
take turns in short bursts (``--burst`` seconds, in the order A B B A, so a linear drift favours neither).
Each pair of neighbouring bursts gives a ratio new ÷ old measured within about two seconds of itself; the
report is their geometric mean with a t-interval over the pairs, and whether that interval lies above
``1 − margin`` (new is no more than ``margin`` slower) or below ``1 + margin``.

Usage: python benchmarks/ab_lockstep.py OLD_CHECKOUT NEW_CHECKOUT [--config 8x16] [--kind native]
       [--pairs 40] [--burst 1.0] [--margin 0.05] [--threads 1]
e.g.   git worktree add --detach /tmp/old 022d94a && python benchmarks/ab_lockstep.py /tmp/old .
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

WORKER = "--worker"
MARK = "ab_lockstep: "  # the workers' replies (the libraries log to stdout too)


def worker(config: str, kind: str, threads: int) -> None:
    """Build the checkout's training step, then for every burst length read on stdin run it that long and
    print the steps/s."""
    import importlib.util

    import torch

    torch.set_num_threads(threads)
    spec = importlib.util.spec_from_file_location("train_throughput", Path("benchmarks/train_throughput.py"))
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    n, S = (int(x) for x in config.split("x"))
    one_step = bench.training_step(S, n, kind)
    print(MARK + json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        seconds, count, t0 = float(line), 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            one_step()
            count += 1
        print(MARK + json.dumps({"steps_per_s": count / (time.perf_counter() - t0)}), flush=True)


def start(checkout: Path, args) -> subprocess.Popen:
    """The worker of ``checkout``, building its loop (both workers build at once; :func:`ready` waits)."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    cmd = [sys.executable, str(Path(__file__).resolve()), WORKER, args.config, args.kind, str(args.threads)]
    return subprocess.Popen(cmd, cwd=checkout, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def ready(proc: subprocess.Popen, checkout: Path) -> subprocess.Popen:
    if not reply(proc).get("ready"):
        raise SystemExit(f"ab_lockstep: the worker of {checkout} did not start (see its message above)")
    return proc


def reply(proc: subprocess.Popen) -> dict:
    """The worker's next reply; other lines it prints are dropped (an empty dict: it ended)."""
    for line in proc.stdout:
        if line.startswith(MARK):
            return json.loads(line[len(MARK) :])
    return {}


def burst(proc: subprocess.Popen, seconds: float) -> float:
    proc.stdin.write(f"{seconds}\n")
    proc.stdin.flush()
    return reply(proc)["steps_per_s"]


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == WORKER:
        return worker(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    p.add_argument("--config", default="8x16", help="n agents x S replicas (default 8x16)")
    p.add_argument("--kind", default="native", help="the loop's algo.update (default native)")
    p.add_argument("--pairs", type=int, default=40)
    p.add_argument("--burst", type=float, default=1.0, help="seconds per burst (default 1.0)")
    p.add_argument("--warmup", type=int, default=4, help="bursts of each side discarded first (default 4)")
    p.add_argument("--margin", type=float, default=0.05)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    from scipy import stats

    from boxpush.learners.native import machine_summary

    print(f"{machine_summary()}; {args.config}, {args.kind} loop, {args.threads} thread(s)")
    old_dir, new_dir = args.old.resolve(), args.new.resolve()
    old, new = start(old_dir, args), start(new_dir, args)
    try:
        ready(old, old_dir), ready(new, new_dir)
        for _ in range(args.warmup):
            burst(old, args.burst), burst(new, args.burst)
        log_ratios, rates = [], {"old": [], "new": []}
        for k in range(args.pairs):  # pairs alternate old-new and new-old: A B B A A B ...
            order = ((old, "old"), (new, "new")) if k % 2 == 0 else ((new, "new"), (old, "old"))
            r = {name: burst(proc, args.burst) for proc, name in order}
            log_ratios.append(math.log(r["new"] / r["old"]))
            for name in r:
                rates[name].append(r[name])
    finally:
        for proc in (old, new):
            proc.stdin.close()
            proc.wait()
    m = len(log_ratios)
    mean = sum(log_ratios) / m
    sd = math.sqrt(sum((x - mean) ** 2 for x in log_ratios) / (m - 1))
    half = stats.t.ppf(0.975, m - 1) * sd / math.sqrt(m)
    lo, mid, hi = math.exp(mean - half), math.exp(mean), math.exp(mean + half)
    for name in ("old", "new"):
        x = sorted(rates[name])
        print(f"{name}: steps/s median {x[m // 2]:.1f}, range {x[0]:.1f}-{x[-1]:.1f} over {m} bursts")
    print(f"new / old: {mid:.3f} (95 % interval {lo:.3f}-{hi:.3f}, {m} pairs of {args.burst:g}-s bursts)")
    if lo >= 1 - args.margin:
        print(f"new is at most {args.margin:.0%} slower than old (the interval lies above {1 - args.margin:.2f})")
    elif hi < 1 - args.margin:
        print(f"new is more than {args.margin:.0%} slower than old")
    else:
        print(f"not established: the interval reaches below {1 - args.margin:.2f}")


if __name__ == "__main__":
    main()
