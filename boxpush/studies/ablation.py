"""Fig. 4's rotation-reward ablation with inference over replicas, and the earlier, shorter study beside it.

    python -m boxpush.studies.ablation SWEEP_OR_RUNS... --out DIR [--then OLD_FIG4_CURVES_CSV] [--window 100]

Reads one n-agent run with R_rot and one without (``train.py`` run folders, or a sweep holding both), and
writes into ``--out``:

* ``fig4_curves.csv``: per episode and preset, the mean over replicas of each replica's moving average of
  R_tot, R_rot and R_tot − R_rot, with its SE over replicas (``report.ablation``'s curves); every
  ``--csv-every``-th episode and the last (the figure uses every episode);
* ``fig4_inference.json``: per preset the final values (the moving average at the last episode, and the
  final greedy score) with a 95 % percentile-bootstrap interval over replicas; the with/without
  differences with their bootstrap interval, Welch's p, Hedges' g and the smallest difference the design
  detects with 80 % power (``inference.difference``);
* ``fig4.png``: the four curves (a)–(d) with SE bands; with ``--then``, the earlier study's curves dashed.

The tests are stated before the numbers in docs/reproduction.md: a claim about the final level compares the
bootstrap interval with the level; the ablation's claim holds when the with-R_rot interval of the difference
(c) − (d) lies above 0.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from ..analysis.cli import expand_runs
from ..analysis.curves import read_records, smooth
from ..analysis.inference import bootstrap_ci, difference
from ..analysis.runs import training_rows
from .report import ablation

# (curve label, preset, term): the paper's Fig. 4 panels
PANELS = (
    ("(a) R_tot with R_rot", "full", "total"),
    ("(b) R_rot", "full", "rotation"),
    ("(c) R_tot - R_rot with R_rot", "full", "total_minus_rotation"),
    ("(d) R_tot without R_rot", "no_rotation", "total"),
)


def inference(rows: list[dict], size: int, window: int) -> dict:
    runs = {
        p: next(r for r in rows if r["n_agents"] == size and (r["rotation"] > 0) == (p == "full"))
        for p in ("full", "no_rotation")
    }
    finals = {}
    for p, row in runs.items():
        rec = read_records(row["_dir"])
        finals[p] = {k: smooth(rec[k], window)[:, -1] for k in ("total", "rotation", "total_minus_rotation")}
        finals[p]["greedy"] = np.asarray(row["final_scores"], float)
    out = {
        "team_size": size,
        "window": window,
        "replicas": {p: len(f["greedy"]) for p, f in finals.items()},
        "episodes": {p: runs[p]["episodes"] for p in runs},
        "env_steps": {p: runs[p]["env_steps"] for p in runs},
    }
    for label, p, k in PANELS:
        x = finals[p][k]
        out[label] = {"mean": float(x.mean()), "ci95": bootstrap_ci(x), "per_replica": [round(float(v), 3) for v in x]}
    for p in finals:
        x = finals[p]["greedy"]
        out[f"final greedy score, {p}"] = {
            "mean": float(x.mean()),
            "ci95": bootstrap_ci(x),
            "per_replica": x.round(3).tolist(),
        }
    out["(c) - (d): training return without the rotation term"] = difference(
        finals["full"]["total_minus_rotation"], finals["no_rotation"]["total"]
    )
    out["final greedy score, with - without R_rot"] = difference(
        finals["full"]["greedy"], finals["no_rotation"]["greedy"]
    )
    return out


def plot(curves: list[dict], path: Path, then: list[dict] | None, size: int, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    colors = {"(a)": "tab:blue", "(b)": "tab:orange", "(c)": "tab:green", "(d)": "tab:red"}
    for label, p, k in PANELS:
        ax = axes[1] if k == "rotation" else axes[0]
        ep = np.array([r["episode"] for r in curves])
        m, se = (np.array([r[f"{p}_{k}_{s}"] for r in curves]) for s in ("mean", "se"))
        c = colors[label[:3]]
        ax.plot(ep, m, color=c, lw=1.2, label=label)
        ax.fill_between(ep, m - se, m + se, color=c, alpha=0.2, lw=0)
        if then:
            ax.plot(
                [int(r["episode"]) for r in then],
                [float(r[f"{p}_{k}_mean"]) for r in then],
                color=c,
                lw=1,
                ls="--",
                label=f"{label[:3]} earlier study ({len(then):,} episodes)",
            )
    for ax in axes:
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("return per episode (moving average, mean over replicas)")
    axes[1].set_ylabel("R_rot per episode")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "runs", nargs="+", type=Path, help="the two run folders (with and without R_rot), or a sweep holding them"
    )
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--then", type=Path, default=None, help="an earlier study's fig4_curves.csv, drawn dashed")
    ap.add_argument("--size", type=int, default=8, help="the team size of the ablation runs")
    ap.add_argument(
        "--window", type=int, default=100, help="moving-average window in episodes (the paper's curves: 100)"
    )
    ap.add_argument(
        "--csv-every",
        type=int,
        default=10,
        help="write every k-th episode's curve values (a moving average of 100 changes little in 10)",
    )
    args = ap.parse_args(argv)
    rows = training_rows(expand_runs(args.runs), args.window)
    try:
        _, curves = ablation(rows, args.size, args.window)
    except ValueError as exc:
        print(f"ablation: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "fig4_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(curves[0]))
        w.writeheader()
        w.writerows(r for r in curves if r["episode"] % args.csv_every == 0 or r["episode"] == len(curves))
    result = inference(rows, args.size, args.window)
    (args.out / "fig4_inference.json").write_text(json.dumps(result, indent=2))
    then = list(csv.DictReader(open(args.then))) if args.then else None
    reps = result["replicas"]
    plot(
        curves,
        args.out / "fig4.png",
        then,
        args.size,
        f"Fig. 4 at the paper's length: n = {args.size}, {reps['full']} + {reps['no_rotation']} replicas, "
        f"{len(curves):,} episodes; band: SE over replicas",
    )
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
