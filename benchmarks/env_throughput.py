"""Env throughput (env-steps/s) of BoxPushEnv beside the raw pymunk loop for the same worlds and substeps.

Both columns are measured in the same run, so read the ratio, not the absolute numbers (noisy machines).

* raw pymunk:  the env's own physics (``PhysicsWorlds``: B worlds in one pymunk space) with the same random
               team pushes, contacts and resets of finished worlds, but no sensing, rewards, tensors or
               TorchRL: what the env costs beyond simulating its worlds.
* naive pymunk: the obvious physics: one space per world and one ``apply_impulse_at_local_point`` per agent
               (boxes put back at the start each step, so no contacts: a lower bound on its cost).
* BoxPushEnv:  ``env.step_and_maybe_reset`` with uniformly random actions (partial resets included).

Usage: ``python benchmarks/env_throughput.py [--batches 1 16 64 256] [--agents 8] [--seconds 2]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pymunk
import torch

from boxpush.env import BoxPushEnv, EnvConfig
from boxpush.env.geometry import push_effect_tables, push_regions
from boxpush.env.physics import PhysicsWorlds
from boxpush.learners.native import machine_summary


def interleaved(fns, seconds: float, rounds: int = 8) -> list[float]:
    """Calls per second of each function, timed in alternating slices so that machine noise hits all alike."""
    for fn in fns:
        fn()
    counts, spent = [0] * len(fns), [0.0] * len(fns)
    for _ in range(rounds):
        for k, fn in enumerate(fns):
            start = time.perf_counter()
            while time.perf_counter() - start < seconds / rounds:
                fn()
                counts[k] += 1
            spent[k] += time.perf_counter() - start
    return [c / t for c, t in zip(counts, spent)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--agents", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = EnvConfig(n_agents=args.agents)
    points, dirs = push_regions(*cfg.box_size)
    rng = np.random.default_rng(0)
    print(machine_summary())
    print(f"n_agents={args.agents}, substeps={cfg.substeps}, torch threads=1")
    print("| B | BoxPushEnv env-steps/s | raw pymunk env-steps/s | env / raw | naive per-agent pymunk env-steps/s |")
    print("|---:|---:|---:|---:|---:|")
    for B in args.batches:
        env = BoxPushEnv(cfg, batch_size=B, seed=0)
        td = env.reset()

        def env_step():
            nonlocal td
            td.set(("agents", "action"), torch.randint(0, 6, (B, args.agents)))
            _, td = env.step_and_maybe_reset(td)

        worlds = PhysicsWorlds(cfg, B)

        dv_table, dw_table = (t.numpy() for t in push_effect_tables(*cfg.box_size, cfg.impulse, cfg.box_mass))
        steps = np.zeros(B, dtype=int)
        start = np.array([cfg.start_position] * B)

        def raw_step():
            # The same workload as the env: random team pushes, contacts, and a reset of each finished world.
            acts = rng.integers(0, 6, (B, args.agents))
            worlds.step(dv_table[acts].sum(1), dw_table[acts].sum(1))
            steps[:] += 1
            done = np.flatnonzero(worlds.wall_contact | worlds.target_contact | (steps >= cfg.max_steps))
            if done.size:
                worlds.set_pose(done, start[: done.size], np.zeros(done.size))
                steps[done] = 0

        spaces = []
        for _ in range(B):
            s = pymunk.Space()
            body = pymunk.Body(cfg.box_mass, pymunk.moment_for_box(cfg.box_mass, tuple(cfg.box_size)))
            body.position = tuple(cfg.start_position)
            s.add(body, pymunk.Poly.create_box(body, tuple(cfg.box_size)))
            for a, b in (((0, 0), (800, 0)), ((800, 0), (800, 800)), ((800, 800), (0, 800)), ((0, 800), (0, 0))):
                s.add(pymunk.Segment(s.static_body, a, b, 1))
            spaces.append((s, body))
        pts = [tuple(map(float, p)) for p in points]
        imp = [tuple(map(float, d)) for d in dirs]

        def naive_step():
            acts = rng.integers(0, 6, (B, args.agents))
            for (s, body), row in zip(spaces, acts):
                for a in row:
                    body.apply_impulse_at_local_point(imp[a], pts[a])
                for _ in range(cfg.substeps):
                    s.step(cfg.step_seconds / cfg.substeps)
                body.position = tuple(cfg.start_position)  # keep it in the arena
                body.velocity = (0.0, 0.0)

        e, r, nv = (B * x for x in interleaved((env_step, raw_step, naive_step), args.seconds))
        print(f"| {B} | {e:,.0f} | {r:,.0f} | {e / r:.0%} | {nv:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
