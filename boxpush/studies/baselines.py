"""IQL against VDN and QMIX: final greedy scores with intervals over replicas, and each method's cost.

    python -m boxpush.studies.baselines SWEEP_OR_RUNS... --out DIR [--window 100]

For every finished run (team size n, algorithm): the final greedy score (20 test episodes per replica after
training) as the mean over replicas with a 95 % percentile-bootstrap interval, the training return of the
last ``--window`` episodes, their mean length and the box's mean angular speed |ω| (how much the team spins
the box; absent for runs recorded before it was logged), wall time and replica-steps per second (of the last
session only, for a run resumed from a checkpoint, which the table marks); and per team size, each joint method
against IQL (``inference.difference``: bootstrap interval of the difference, Welch's p, Hedges' g, the
smallest difference the design detects with 80 % power), and the outcome of the test docs/baselines.md
states for it: "the joint method fails" holds if the difference's interval at the family's Bonferroni level
(1 − 0.05/K over the K comparisons made) lies wholly below −``FAIL_MARGIN``, does not hold if it lies wholly
above, and is not established otherwise. Writes ``baselines.csv``, ``baselines.json`` and ``replicas.csv``
(each replica's numbers) into ``--out`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from ..analysis.cli import expand_runs
from ..analysis.curves import read_records, run_info
from ..analysis.inference import CONFIDENCE, bootstrap_ci, difference
from ..analysis.runs import resumed, training_rows
from ..training.layout import RESULT_FILE
from .fig5_claims import FAILS, HOLDS, OPEN

# "fails": a joint method scores more than 10 points below IQL (the design searches' rule, docs/design_search.md)
FAIL_MARGIN = 10.0


def fails_outcome(interval: tuple[float, float]) -> str:
    """The outcome of "joint − IQL < −FAIL_MARGIN" on ``interval``: holds, does not hold, or not established."""
    lo, hi = interval
    if hi < -FAIL_MARGIN:
        return HOLDS
    if lo > -FAIL_MARGIN:
        return FAILS
    return OPEN


def rows_by_method(runs: list[Path], window: int) -> list[dict]:
    out = []
    for row in training_rows(runs, window):
        algo = run_info(row["_dir"])["algo"]
        scores = np.asarray(row["final_scores"], float)
        lo, hi = bootstrap_ci(scores)
        out.append(
            {
                "n_agents": row["n_agents"],
                "algo": algo,
                "replicas": len(scores),
                "episodes": row["episodes"],
                "final_score_mean": float(scores.mean()),
                "final_score_ci_low": lo,
                "final_score_ci_high": hi,
                "final_scores": scores.round(2).tolist(),
                "train_return_last_mean": row["train_return_last_mean"],
                "train_score_last_mean": row["train_score_last_mean"],
                "rotation_last_mean": row["rotation_last_mean"],
                "length_last_mean": row["length_last_mean"],
                "angular_speed_last_mean": row["angular_speed_last_mean"],
                "wall_seconds": row["wall_seconds"],
                "resumed": resumed(json.loads((row["_dir"] / RESULT_FILE).read_text())),
                "replica_steps_per_second": row["replica_steps_per_second"],
                "run": str(row["_dir"]),
            }
        )
    order = {"iql": 0, "vdn": 1, "qmix": 2}
    return sorted(out, key=lambda r: (r["n_agents"], order.get(r["algo"], 9), r["algo"]))


def replica_rows(rows: list[dict], window: int) -> list[dict]:
    """One row per replica of every run in ``rows``: its final greedy score and, over its last ``window``
    training episodes, the mean return, R_rot, length and the box's angular speed |ω| (NaN for runs recorded
    before it was logged): the data behind each method's means and the spread between its replicas."""
    out = []
    for row in rows:
        rec = read_records(Path(row["run"]))
        last = {k: rec[k][:, -window:].mean(1) for k in ("total", "rotation", "length", "angular_speed")}
        for r, score in enumerate(row["final_scores"]):
            out.append(
                {
                    "run": Path(row["run"]).name,
                    "n_agents": row["n_agents"],
                    "algo": row["algo"],
                    "replica": r,
                    "final_score": score,
                    **{f"{k}_last_mean": round(float(v[r]), 4) for k, v in last.items()},
                }
            )
    return out


def against_iql(rows: list[dict]) -> list[dict]:
    """Each joint method's final scores against IQL's at its team size (rows of ``rows_by_method``): the
    difference with its 95 % interval, its interval at the family's Bonferroni level over all the
    comparisons made, and the outcome of "the joint method fails" on the latter."""
    pairs = []  # (joint method's row, IQL's row at its team size)
    for n in sorted({r["n_agents"] for r in rows}):
        iql = [r for r in rows if r["n_agents"] == n and r["algo"] == "iql"]
        pairs += [(r, iql[0]) for r in rows if r["n_agents"] == n and r["algo"] != "iql" and iql]
    family = 1 - (1 - CONFIDENCE) / max(len(pairs), 1)
    versus = []
    for r, iql in pairs:
        in_family = difference(r["final_scores"], iql["final_scores"], confidence=family)["ci95"]
        versus.append(
            {
                "n_agents": r["n_agents"],
                "method": r["algo"],
                **difference(r["final_scores"], iql["final_scores"]),
                "family_confidence": family,
                "ci_family": in_family,
                "fails": fails_outcome(in_family),
            }
        )
    return versus


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="sweep or run folders")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--window", type=int, default=100)
    args = ap.parse_args(argv)
    rows = rows_by_method(expand_runs(args.runs), args.window)
    versus = against_iql(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    fields = [k for k in rows[0] if k not in ("final_scores", "run")]
    with open(args.out / "baselines.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    (args.out / "baselines.json").write_text(json.dumps({"runs": rows, "against_iql": versus}, indent=2))
    replicas = replica_rows(rows, args.window)
    with open(args.out / "replicas.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(replicas[0]))
        w.writeheader()
        w.writerows(replicas)
    last = f"last {args.window}"
    print(
        f"| n | method | replicas | final greedy score (95 % CI) | training return, {last} | episode length, {last} "
        f"| R_rot, {last} | box |ω| (rad/s), {last} | wall time | replica-steps/s |"
    )
    print("|---:|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        spin = r["angular_speed_last_mean"]
        print(
            f"| {r['n_agents']} | {r['algo']} | {r['replicas']} | {r['final_score_mean']:.1f} "
            f"({r['final_score_ci_low']:.1f}–{r['final_score_ci_high']:.1f}) | {r['train_return_last_mean']:.1f} | "
            f"{r['length_last_mean']:.1f} | {r['rotation_last_mean']:.2f} | {'-' if spin is None else f'{spin:.4f}'} | "
            f"{r['wall_seconds'] / 60:.1f} min{' (resumed)' if r['resumed'] else ''} | "
            f"{r['replica_steps_per_second']:.0f} |"
        )
    if any(r["resumed"] for r in rows):
        print("\n(resumed): the run was resumed from a checkpoint; its wall time and rate are its last session's")
    if not versus:
        return 0
    level = f"{100 * versus[0]['family_confidence']:.2f}".rstrip("0").rstrip(".")
    print(
        f"\n| n | method − IQL | difference (95 % CI) | {level} % CI | fails (below −{FAIL_MARGIN:g}) | Welch p "
        "| Hedges' g | detectable at 80 % power |"
    )
    print("|---:|---|---|---|---|---:|---:|---:|")
    for v in versus:
        (lo, hi), (flo, fhi) = v["ci95"], v["ci_family"]
        print(
            f"| {v['n_agents']} | {v['method']} | {v['difference']:+.1f} ({lo:+.1f} to {hi:+.1f}) | "
            f"{flo:+.1f} to {fhi:+.1f} | {v['fails']} | {v['welch_p']:.2f} | {v['hedges_g']:+.2f} | "
            f"{v['min_detectable_difference']:.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
