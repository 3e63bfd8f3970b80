"""Where one fused update of all S × n agents spends its time, and how far each part is from this machine's
limits.

For one (n agents, S replicas), one thread: the fused update (``FusedDQNUpdate`` + the fused Adam step) on a
fixed minibatch with stored targets, as training runs it, profiled over ``--updates`` calls with
``torch.profiler``. Every operator is listed with its time per update, the floating-point work and the
memory traffic it needs at the least (operands read once, results written once), what it reaches of each,
and its floor: the larger of work / matmul peak and traffic / copy bandwidth, both measured here in the
same run (a 2048² float32 matmul; a copy between two 16 MB buffers, held by the last-level cache as the
update's working set is). The sum of the floors is what this
update would cost if every operator ran at the machine's limit; the measured total over it says how far the
update is from the physical limit, and the table says where the gap is.

With ``--native``: the native update (``algo.update=native``, ``boxpush/learners/native.py``) instead, built
with ``-DBOXPUSH_PROFILE`` so that its C loop counts the cycles of each part (time-stamp counter, summed
over networks); each part's products against the matmul peak, and Adam's traffic (parameter and two
moments read and written; its gradients never leave the cache) as a rate.

Usage: ``python benchmarks/update_profile.py [--config 8x16] [--updates 50] [--native]``
"""

from __future__ import annotations

import argparse
import math
import time

import torch
from torch.profiler import profile

from boxpush.env import EnvConfig
from boxpush.learners.iql import IQLearners
from boxpush.learners.native import machine_summary
from boxpush.learners.optim import fused_adam_step
from boxpush.learners.schema import IQLConfig

OBS, FLOAT = EnvConfig().obs_size, 4  # the paper's 76 inputs; bytes per float32
# operators that only make views (no work, no traffic)
MATMULS = ("aten::bmm", "aten::baddbmm")
VIEWS = {
    f"aten::{v}"
    for v in (
        "view",
        "as_strided",
        "transpose",
        "slice",
        "select",
        "unsqueeze",
        "squeeze",
        "expand",
        "reshape",
        "detach",
        "alias",
        "t",
        "permute",
        "_reshape_alias",
        "empty",
        "lift_fresh",
    )
}


def best_seconds(fn, repeats: int = 5) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def machine() -> tuple[float, float, float]:
    """float32 matmul peak (FLOP/s), and the bandwidth (bytes/s, read + write) of a copy between two 16 MB
    buffers, which the last-level cache holds (the update's whole working set, about 40 MB at n = 8, S = 16,
    fits this CPU's L3), and between two 256 MB buffers, which it does not."""
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    peak = 2 * 2048**3 / best_seconds(lambda: a @ b)
    rates = []
    for mb in (16, 256):
        src, dst = torch.randn(mb * 2**18), torch.empty(mb * 2**18)
        rates.append(2 * src.numel() * FLOAT / best_seconds(lambda: dst.copy_(src)))
    return peak, rates[0], rates[1]


def work(name: str, shapes: list, params: int) -> tuple[float, float]:
    """(FLOP, bytes) an operator needs at the least, from its input shapes."""
    numel = lambda s: math.prod(s) if s else 0
    if name in MATMULS:
        a, b = (shapes[1], shapes[2]) if name == "aten::baddbmm" else (shapes[0], shapes[1])
        G, M, K = a
        N = b[-1]
        return 2.0 * G * M * K * N, FLOAT * G * (M * K + K * N + M * N)
    if name == "aten::_fused_adam_":  # reads parameter, gradient and both moments, writes three of them
        return 10.0 * params, 7.0 * FLOAT * params
    tensors = [s for s in shapes if s]
    if name in VIEWS or not tensors:
        return 0.0, 0.0
    out = max(numel(s) for s in tensors)
    return float(out), FLOAT * (sum(numel(s) for s in tensors) + (0 if name.endswith("_") else out))


# the native update's parts (the PHASE marks of dqn_kernel.c) and the products each does per network,
# as (rows, inner, columns) of C [rows, columns] = A [rows, inner] B [inner, columns]
NATIVE_PARTS = (
    ("setup, the newest step's TD target", ()),
    ("h1 = relu(x w1 + b1)", (("B", "O", "H1"),)),
    ("h2 = relu(h1 w2 + b2)", (("B", "H1", "H2"),)),
    ("heads [V, A] (padded to HW columns), loss", (("B", "H2", "HW"),)),
    ("heads' gradients, d_h2", (("H2", "B", "HW"), ("B", "NH", "H2"))),
    ("dw2 = h1^T d_h2", (("H1", "B", "H2"),)),
    ("d_h1 = d_h2 w2^T (w2 transposed first)", (("B", "H2", "H1"),)),
    ("dw1 = x^T d_h1", (("O", "B", "H1"),)),
    ("gradients into the parameters' layouts", ()),
    ("Adam (parameters and moments read and written)", ()),
)


def native_profile(args) -> None:
    import ctypes

    from boxpush.learners.native import NativeDQNUpdate

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    torch.manual_seed(0)
    n, S = (int(v) for v in args.config.split("x"))
    cfg = IQLConfig(update="fused")  # its learners' networks and Adam; the native update is built beside
    learners = IQLearners(cfg, (S, n), OBS)
    update = NativeDQNUpdate(learners.qnet, learners.optimizer, profile=True)
    G, B = S * n, cfg.batch_size
    x, action, y = torch.randn(G, B, OBS), torch.randint(0, 6, (G, B)), torch.randn(G, B)
    rows = torch.arange(G * B).view(G, B)
    params = sum(p.numel() for p in learners.qnet.parameters())
    for _ in range(10):
        update(x, rows, action, y)
    cycles = (ctypes.c_double * 16).in_dll(update.lib, "boxpush_phase_cycles")
    for i in range(16):
        cycles[i] = 0.0
    t0 = time.perf_counter()
    for _ in range(args.updates):
        update(x, rows, action, y)
    wall = (time.perf_counter() - t0) / args.updates
    peak, bandwidth, dram = machine()
    counted = sum(cycles)
    per_cycle = wall / counted * args.updates if counted else 0.0  # seconds per counted cycle, from the wall time
    h1, h2 = cfg.hidden
    VW = update.lib.vector_width  # the heads are padded to whole vectors, 16 columns on AVX-512 (dqn_kernel.c)
    dims = {"B": B, "O": OBS, "H1": h1, "H2": h2, "NH": 7, "HW": 16 if VW == 16 else -(-7 // VW) * VW}
    print(machine_summary())
    print(
        f"n = {n}, S = {S}: {G} networks, {params:,} parameters; one thread; matmul peak {peak / 1e9:.0f} GFLOP/s, "
        f"copy bandwidth {bandwidth / 1e9:.1f} GB/s in the last-level cache ({dram / 1e9:.1f} GB/s beyond it)"
    )
    print(
        f"native update: {wall * 1e3:.2f} ms per update of all networks (mean of {args.updates}), "
        f"{G / wall:,.0f} agent-updates/s\n"
    )
    print("| part | ms | GFLOP/s | GB/s | floor ms | ms / floor |")
    print("|---|---:|---:|---:|---:|---:|")
    limit = 0.0
    for i, (label, products) in enumerate(NATIVE_PARTS):
        ms = cycles[i] * per_cycle / args.updates * 1e3
        flop = G * sum(2.0 * math.prod(dims.get(d, d) for d in p) for p in products)
        floor = flop / peak
        limit += floor
        # Adam's bytes: parameter and both moments read and written (its gradients stay in cache); the
        # moments were fetched during the products, so its time is not bounded by the copy bandwidth
        traffic = 6 * FLOAT * params if label.startswith("Adam") else 0.0
        rate = f"{flop / ms / 1e6:.0f}" if products else "-"
        rate_b = f"{traffic / ms / 1e6:.0f}" if traffic else "-"
        print(
            f"| {label} | {ms:.3f} | {rate} | {rate_b} | "
            + (f"{floor * 1e3:.3f} | {ms / floor / 1e3:.1f} |" if floor else "- | - |")
        )
    print(
        f"\nthe products at the matmul peak: {limit * 1e3:.2f} ms = {G / limit:,.0f} agent-updates/s; measured "
        f"{wall * 1e3:.2f} ms ({wall / limit:.1f}x); Adam's traffic alone at the copy bandwidth would take "
        f"{6 * FLOAT * params / bandwidth * 1e3:.2f} ms"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="8x16", help="n_agents x n_seeds")
    ap.add_argument("--updates", type=int, default=50)
    ap.add_argument("--rows", type=int, default=16, help="operators listed (the rest are summed in one line)")
    ap.add_argument("--native", action="store_true", help="profile the native update's parts instead")
    args = ap.parse_args()
    if args.native:
        return native_profile(args)
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    torch.manual_seed(0)
    n, S = (int(v) for v in args.config.split("x"))
    cfg = IQLConfig(update="fused")
    learners = IQLearners(cfg, (S, n), OBS)
    G, B = S * n, cfg.batch_size
    x, action, y = torch.randn(G, B, OBS), torch.randint(0, 6, (G, B)), torch.randn(G, B)
    params = sum(p.numel() for p in learners.qnet.parameters())

    def update():
        learners.updater.fused(x, action, y=y)
        fused_adam_step(learners.optimizer)

    for _ in range(10):
        update()
    wall = best_seconds(lambda: [update() for _ in range(10)]) / 10
    with profile(record_shapes=True) as prof:
        for _ in range(args.updates):
            update()
    peak, bandwidth, dram = machine()
    rows = []
    for ev in prof.key_averages(group_by_input_shape=True):
        if ev.self_cpu_time_total <= 0:
            continue
        calls = ev.count / args.updates
        flop, traffic = (v * calls for v in work(ev.key, ev.input_shapes, params))
        kind = "matmul" if ev.key in MATMULS else "adam" if ev.key == "aten::_fused_adam_" else "other"
        # the floor: matmuls at the matmul peak, Adam's traffic at the cache's copy bandwidth; the small
        # elementwise passes work in L2 and get none (their cost is what they measure)
        floor = flop / peak if kind == "matmul" else traffic / bandwidth if kind == "adam" else 0.0
        shapes = " ".join("x".join(map(str, s)) for s in ev.input_shapes if s)
        rows.append(
            (
                ev.self_cpu_time_total / 1e3 / args.updates,
                ev.key.replace("aten::", ""),
                shapes[:48],
                calls,
                flop,
                traffic,
                floor * 1e3,
                kind,
            )
        )
    rows.sort(reverse=True)
    total = sum(r[0] for r in rows)
    print(machine_summary())
    print(
        f"n = {n}, S = {S}: {G} networks, {params:,} parameters; one thread; matmul peak {peak / 1e9:.0f} GFLOP/s, "
        f"copy bandwidth {bandwidth / 1e9:.1f} GB/s in the last-level cache ({dram / 1e9:.1f} GB/s beyond it)"
    )
    print(
        f"update: {wall * 1e3:.2f} ms wall (best of 5 x 10 updates), {G / wall:,.0f} agent-updates/s; "
        f"profiled operators {total:.2f} ms per update\n"
    )
    print("| operator | inputs | calls | ms | GFLOP/s | GB/s | floor ms | ms / floor |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for ms, name, shapes, calls, flop, traffic, floor, _ in rows[: args.rows]:
        print(
            f"| {name} | {shapes} | {calls:g} | {ms:.3f} | {flop / ms / 1e6:.0f} | {traffic / ms / 1e6:.1f} | "
            + (f"{floor:.3f} | {ms / floor:.1f} |" if floor > 0 else "- | - |")
        )
    rest = rows[args.rows :]
    if rest:
        print(f"| {len(rest)} others | | | {sum(r[0] for r in rest):.3f} | | | | |")
    print()
    for kind, label in (
        ("matmul", "the batched matrix products"),
        ("adam", "the fused Adam step"),
        ("other", "everything else (elementwise passes, copies, dispatch)"),
    ):
        part = [r for r in rows if r[7] == kind]
        ms, floor = sum(r[0] for r in part), sum(r[6] for r in part)
        bound = f", floor {floor:.2f} ms ({ms / floor:.1f}x)" if floor else ""
        print(f"{label}: {ms:.2f} ms{bound}")
    limit = sum(r[6] for r in rows)
    print(
        f"physical limit (matmuls at the peak, Adam at the copy bandwidth, nothing else): {limit:.2f} ms = "
        f"{G / limit * 1e3:,.0f} agent-updates/s; measured {wall * 1e3:.2f} ms ({wall * 1e3 / limit:.1f}x)"
    )


if __name__ == "__main__":
    main()
