"""A team that pushes uniformly at random: the level a learned team must leave, and how much it turns the box.

    python -m boxpush.analysis.random_team --sizes 1 4 8 --out docs/baselines/random_team.json

For each team size n, ``--worlds`` worlds of ``BoxPushEnv(EnvConfig(n_agents=n), seed=--seed)`` (the T task,
Table 2's world) each play ``--episodes-per-world`` episodes; every agent picks one of the 6 pushes uniformly
at random at every step, from a generator of its own seeded with ``--seed``. Per size: the mean final score
with a 95 % percentile-bootstrap interval over episodes, the share of episodes scoring above 50, the share
ending at a wall, the mean episode length and the box's mean |ω| per episode (rad/s, as episodes.csv records
it). Writes the numbers as JSON to ``--out`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from ..env import BoxPushEnv, EnvConfig
from ..env.episodes import run_episodes
from ..env.geometry import N_ACTIONS
from .inference import bootstrap_ci


def random_team(n_agents: int, worlds: int, episodes_per_world: int, seed: int) -> dict:
    """The episode statistics of a team of ``n_agents`` pushing at random (see the module's docstring)."""
    env = BoxPushEnv(EnvConfig(n_agents=n_agents), batch_size=worlds, seed=seed)
    pushes = torch.Generator().manual_seed(seed)
    res = run_episodes(
        env, lambda td: torch.randint(0, N_ACTIONS, (worlds, n_agents), generator=pushes), episodes_per_world
    )
    score = res["score"].double()
    return {
        "n_agents": n_agents,
        "episodes": len(score),
        "score_mean": float(score.mean()),
        "score_ci95": bootstrap_ci(score.numpy()),
        "share_above_50": float((score > 50).double().mean()),
        "share_at_wall": float(res["wall"].double().mean()),
        "length_mean": float(res["length"].double().mean()),
        "angular_speed_mean": float(res["angular_speed"].mean()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 8], help="team sizes")
    ap.add_argument("--worlds", type=int, default=200, help="worlds stepped side by side per size")
    ap.add_argument("--episodes-per-world", type=int, default=5)
    ap.add_argument("--seed", type=int, default=5, help="seeds the worlds and the pushes")
    ap.add_argument("--out", type=Path, help="JSON file to write")
    args = ap.parse_args(argv)
    for name in ("worlds", "episodes_per_world"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if min(args.sizes) < 1:
        ap.error("--sizes must be >= 1")
    rows = [random_team(n, args.worlds, args.episodes_per_world, args.seed) for n in args.sizes]
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        settings = {k: getattr(args, k) for k in ("worlds", "episodes_per_world", "seed")}
        args.out.write_text(json.dumps({"settings": settings, "sizes": rows}, indent=2) + "\n")
    print("| n | episodes | score (95 % CI) | above 50 | at a wall | length | box \\|ω\\| (rad/s) |")
    print("|---:|---:|---|---:|---:|---:|---:|")
    for r in rows:
        lo, hi = r["score_ci95"]
        print(
            f"| {r['n_agents']} | {r['episodes']} | {r['score_mean']:.1f} ({lo:.1f}–{hi:.1f}) | "
            f"{r['share_above_50']:.1%} | {r['share_at_wall']:.1%} | {r['length_mean']:.1f} | "
            f"{r['angular_speed_mean']:.3f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
