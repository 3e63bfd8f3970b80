"""The training table of a sweep, one row per finished run, with the per-replica numbers that later comparisons need.

    python -m boxpush.analysis.training_table SWEEP_OR_RUNS... --out training.csv [--window 100]

Per run (``report.training_rows``): team size, C_r, replicas, episodes, env steps, wall time, and the final
greedy score of every replica (``final_scores``, a JSON list) with its mean, a 95 % percentile-bootstrap
interval over replicas (``inference.bootstrap_ci``), its range and the mean of the best half (the replicas a
transfer matrix keeps); the training return and episode length of the last ``--window`` episodes.

``outputs/`` lives on one machine: when ``--out`` exists, its rows of (team size, C_r) that none of the given
runs has are kept, so a table can grow as parts of a study finish on different machines or sessions. The
table is printed as Markdown too.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from ..evaluation.schema import kept_replicas
from ..training.layout import RESULT_FILE
from .cli import expand_runs
from .inference import bootstrap_ci
from .runs import training_rows

FIELDS = (
    "run",
    "n_agents",
    "rotation",
    "replicas",
    "episodes",
    "env_steps",
    "wall_seconds",
    "final_score_mean",
    "final_score_ci95_low",
    "final_score_ci95_high",
    "final_score_min",
    "final_score_max",
    "best_half_mean",
    "final_scores",
    "train_return_last_mean",
    "length_last_mean",
    "replica_steps_per_second",
)


def table_row(row: dict) -> dict:
    scores = np.asarray(row["final_scores"], float)
    low, high = bootstrap_ci(scores)
    best = np.sort(scores)[::-1][: kept_replicas(len(scores))]  # the replicas the transfer matrix keeps
    return {
        "run": row["run"],
        "n_agents": row["n_agents"],
        "rotation": row["rotation"],
        "replicas": len(scores),
        "episodes": row["episodes"],
        "env_steps": row["env_steps"],
        "wall_seconds": row["wall_seconds"],
        "final_score_mean": float(scores.mean()),
        "final_score_ci95_low": low,
        "final_score_ci95_high": high,
        "final_score_min": float(scores.min()),
        "final_score_max": float(scores.max()),
        "best_half_mean": float(best.mean()),
        "final_scores": json.dumps([round(float(s), 4) for s in scores]),
        "train_return_last_mean": row["train_return_last_mean"],
        "length_last_mean": row["length_last_mean"],
        "replica_steps_per_second": row["replica_steps_per_second"],
    }


def read_table(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != FIELDS:
            raise ValueError(f"{path} is not a training table of this version (its columns differ)")
        return list(reader)


def key(row: dict) -> tuple[int, float]:
    return int(row["n_agents"]), float(row["rotation"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m boxpush.analysis.training_table", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders or sweep folders (their finished runs)")
    ap.add_argument("--out", type=Path, required=True, help="the CSV to write (rows it has for other runs are kept)")
    ap.add_argument("--window", type=int, default=100, help="episodes at the end averaged for the training return")
    args = ap.parse_args(argv)
    try:
        runs = [r for r in expand_runs(args.runs) if (r / RESULT_FILE).exists()]
        if not runs:
            raise FileNotFoundError(f"no finished run (with result.json) in {', '.join(args.runs)}")
        rows = [table_row(r) for r in training_rows(runs, args.window)]
        new = {key(r) for r in rows}
        kept = [r for r in read_table(args.out) if key(r) not in new] if args.out.exists() else []
    except (FileNotFoundError, ValueError) as exc:
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    for r in kept:
        print(f"kept from {args.out}: n = {r['n_agents']}, C_r = {r['rotation']} (run {r['run']})")
    rows = sorted(kept + rows, key=lambda r: (key(r)[0], -key(r)[1]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    print("| n | C_r | replicas | episodes | env steps | final greedy score (95 % interval), range | best half |")
    print("|---:|---:|---:|---:|---:|---|---:|")
    for r in rows:
        print(
            f"| {r['n_agents']} | {float(r['rotation']):g} | {r['replicas']} | {r['episodes']} | {int(float(r['env_steps'])):,} | "
            f"{float(r['final_score_mean']):.1f} ({float(r['final_score_ci95_low']):.1f}–{float(r['final_score_ci95_high']):.1f}), "
            f"{float(r['final_score_min']):.0f}–{float(r['final_score_max']):.0f} | {float(r['best_half_mean']):.1f} |"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
