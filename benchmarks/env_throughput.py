"""Env throughput (env-steps/s) of BoxPushEnv beside the raw pymunk loop for the same worlds and substeps.

Both columns are measured in the same run, so read the ratio, not the absolute numbers (noisy machines).

* raw pymunk:  the env's own physics (``PhysicsWorlds``: B worlds in one pymunk space) with the same random
               team pushes, contacts and resets of finished worlds, but no sensing, rewards, tensors or
               TorchRL: what the env costs beyond simulating its worlds.
* naive pymunk: the obvious physics: one space per world and one ``apply_impulse_at_local_point`` per agent
               (boxes put back at the start each step, so no contacts: a lower bound on its cost).
* BoxPushEnv:  ``env.step_and_maybe_reset`` with uniformly random actions (partial resets included), one
               column per task and reward preset (``--tasks``, ``--rewards``; the pymunk columns use the first
               task); ``÷ first`` is each later column's rate over the first one's (``--rewards full
               difference``: the cost of the counterfactual worlds of difference rewards).

Usage: ``python benchmarks/env_throughput.py [--batches 1 16 64 256] [--agents 4 8] [--seconds 2]
[--tasks t t_obstacles] [--rewards full difference]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pymunk
import torch

from boxpush.env import BoxPushEnv, EnvConfig, reward_preset
from boxpush.env.geometry import push_effect_tables, push_regions
from boxpush.env.physics import PhysicsWorlds
from boxpush.env.task import task_preset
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


def env_stepper(env: BoxPushEnv, n_agents: int):
    """One env step with uniformly random actions per call."""
    td = env.reset()
    B = env.batch_size[0]

    def env_step():
        nonlocal td
        td.set(("agents", "action"), torch.randint(0, 6, (B, n_agents)))
        _, td = env.step_and_maybe_reset(td)

    return env_step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--agents", type=int, nargs="+", default=[8], help="team sizes, one row each per batch size")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--tasks", nargs="+", default=["t", "t_obstacles"], help="tasks (conf/task/), one column each")
    ap.add_argument("--rewards", nargs="+", default=["full"], help="reward presets (conf/reward/), one column each")
    args = ap.parse_args()
    torch.set_num_threads(1)
    tasks = [task_preset(name) for name in args.tasks]
    rewards = [reward_preset(name).with_gamma(0.99) for name in args.rewards]  # (a shaped preset needs a γ)
    combos = [(t, name, r) for t in tasks for name, r in zip(args.rewards, rewards)]
    task = tasks[0]
    box = task.box
    points, dirs = push_regions(*box.size)
    rng = np.random.default_rng(0)
    print(machine_summary())
    substeps = EnvConfig().substeps
    print(f"n_agents={args.agents}, substeps={substeps}, torch threads=1; pymunk columns: task {task.name}")
    label = lambda t, r: t.name if len(rewards) == 1 else f"{t.name}, {r}"
    first = label(combos[0][0], combos[0][1])
    env_columns = [f"BoxPushEnv {label(t, r)} env-steps/s" for t, r, _ in combos]
    env_columns += [f"{label(t, r)} ÷ {first}" for t, r, _ in combos[1:]]
    print(
        f"| n | B | {' | '.join(env_columns)} | raw pymunk env-steps/s | env / raw | naive per-agent pymunk env-steps/s |"
    )
    print("|---:" * (len(env_columns) + 5) + "|")
    for n_agents, B in ((n, B) for n in args.agents for B in args.batches):
        cfg = EnvConfig(n_agents=n_agents)
        env_steps = [
            env_stepper(BoxPushEnv(cfg, reward, batch_size=B, seed=0, task=t), n_agents) for t, _, reward in combos
        ]

        worlds = PhysicsWorlds(cfg, task, B)

        dv_table, dw_table = (t.numpy() for t in push_effect_tables(*box.size, cfg.impulse, box.mass))
        steps = np.zeros(B, dtype=int)
        start = np.array([task.start.position] * B)

        def raw_step():
            # The same workload as the env: random team pushes, contacts, and a reset of each finished world.
            acts = rng.integers(0, 6, (B, n_agents))
            worlds.step(dv_table[acts].sum(1), dw_table[acts].sum(1))
            steps[:] += 1
            done = np.flatnonzero(worlds.wall_contact | worlds.target_contact | (steps >= cfg.max_steps))
            if done.size:
                worlds.set_pose(done, start[: done.size], np.zeros(done.size))
                steps[done] = 0

        spaces = []
        for _ in range(B):
            s = pymunk.Space()
            body = pymunk.Body(box.mass, pymunk.moment_for_box(box.mass, tuple(box.size)))
            body.position = tuple(task.start.position)
            s.add(body, pymunk.Poly.create_box(body, tuple(box.size)))
            for a, b in (((0, 0), (800, 0)), ((800, 0), (800, 800)), ((800, 800), (0, 800)), ((0, 800), (0, 0))):
                s.add(pymunk.Segment(s.static_body, a, b, 1))
            spaces.append((s, body))
        pts = [tuple(map(float, p)) for p in points]
        imp = [tuple(map(float, d)) for d in dirs]

        def naive_step():
            acts = rng.integers(0, 6, (B, n_agents))
            for (s, body), row in zip(spaces, acts):
                for a in row:
                    body.apply_impulse_at_local_point(imp[a], pts[a])
                for _ in range(cfg.substeps):
                    s.step(cfg.step_seconds / cfg.substeps)
                body.position = tuple(task.start.position)  # keep it in the arena
                body.velocity = (0.0, 0.0)

        *es, r, nv = (B * x for x in interleaved((*env_steps, raw_step, naive_step), args.seconds))
        cells = [f"{e:,.0f}" for e in es] + [f"{e / es[0]:.2f}" for e in es[1:]]
        print(f"| {n_agents} | {B} | {' | '.join(cells)} | {r:,.0f} | {es[0] / r:.0%} | {nv:,.0f} |", flush=True)


if __name__ == "__main__":
    main()
