"""Fig. 4's rotation-reward ablation with inference over replicas, and the earlier, shorter study beside it.

    python -m boxpush.studies.ablation SWEEP_OR_RUNS... --out DIR [--then OLD_FIG4_CURVES_CSV] [--window 100]

Reads the n-agent runs with R_rot and without (``train.py`` run folders, or sweeps holding them; a preset
trained in parts, one run per seed, has its replicas pooled), and writes into ``--out``:

* ``fig4_curves.csv``: per episode and preset, the mean over replicas of each replica's moving average of
  R_tot, R_rot and R_tot − R_rot, with its SE over replicas (``report.ablation``'s curves); every
  ``--csv-every``-th episode and the last (the figure uses every episode);
* ``fig4_replica_curves.csv``: every replica's curve in bins of ``--bin-episodes`` episodes;
* ``fig4_inference.json``: per preset the final values (the moving average at the last episode, and the
  final greedy score) with a 95 % percentile-bootstrap interval over replicas and the family's interval;
  the mean curve's largest fall over the last half and R_rot's first fall, bootstrapped over whole
  replica curves; the with/without differences with their bootstrap interval, Welch's p, Hedges' g and the
  smallest difference the design detects with 80 % power (``inference.difference``); the outcomes;
* ``fig4.png``: the four curves (a)–(d) with SE bands; with ``--then``, the earlier study's curves dashed.

The tests are stated before the numbers in docs/reproduction.md ("Fig. 4 with 16 replicas per arm"): three
primary tests, each read from its interval at 1 − 0.05/3 (``FAMILY_CONFIDENCE``), with three outcomes
(holds, does not hold, not established) against the boundaries defined below.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from ..analysis.cli import expand_runs
from ..analysis.curves import read_records, smooth
from ..analysis.inference import bootstrap_ci, difference
from ..analysis.runs import training_rows
from ..stats import CONFIDENCE
from .fig5_claims import FAILS, HOLDS, OPEN
from .report import ablation, ablation_runs, pooled_records, pooled_scores

# The pre-stated tests (docs/reproduction.md, "Fig. 4 with 16 replicas per arm"): three primary tests, each
# read from its interval at 1 - 0.05/3 (Bonferroni), with these boundaries
PRIMARY = 3
FAMILY_CONFIDENCE = 1 - (1 - CONFIDENCE) / PRIMARY
LEVEL = 90.0  # (a) "almost 100": the final R_tot above 90
STABLE_FALL = 10.0  # (a) "stays stable": the mean curve falls less than 10 points over the last half
ROTATION_NEAR_0 = 0.05  # (b) "about 0", and the least fall that counts as "first falls"
ABLATION_MARGIN = 5.0  # (c)/(d): a difference within ±5 is no effect (the paper's is about 20 points)
CURVE_RESAMPLES = 2_000  # each resample averages R whole curves
REPLICA_CURVE_COLUMNS = ("total", "rotation", "total_minus_rotation", "score", "length")

# (curve label, preset, term): the paper's Fig. 4 panels
PANELS = (
    ("(a) R_tot with R_rot", "full", "total"),
    ("(b) R_rot", "full", "rotation"),
    ("(c) R_tot - R_rot with R_rot", "full", "total_minus_rotation"),
    ("(d) R_tot without R_rot", "no_rotation", "total"),
)


def drawdown(curve: np.ndarray) -> float:
    """How far a curve falls below its own running best at its worst point (0 for a curve that never falls)."""
    return float(np.max(np.maximum.accumulate(curve) - curve))


def mean_curve_ci(curves: np.ndarray, statistic, seed: int = 0) -> dict:
    """``statistic`` of the mean curve over replicas (``curves`` ``[R, E]``), with percentile bootstrap
    intervals over replicas (each resample draws R whole curves with replacement) at 95 % and at the family's
    level, both read from one bootstrap distribution."""
    res = stats.bootstrap(
        (np.arange(len(curves)),),
        lambda idx: statistic(curves[idx.astype(int)].mean(0)),
        vectorized=False,
        n_resamples=CURVE_RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    interval = lambda c: tuple(
        float(q) for q in np.percentile(res.bootstrap_distribution, [50 * (1 - c), 50 * (1 + c)])
    )
    return {
        "value": float(statistic(curves.mean(0))),
        "ci95": interval(CONFIDENCE),
        "ci_family": interval(FAMILY_CONFIDENCE),
    }


def _with_family(x: np.ndarray) -> dict:
    return {
        "mean": float(x.mean()),
        "ci95": bootstrap_ci(x),
        "ci_family": bootstrap_ci(x, FAMILY_CONFIDENCE),
        "per_replica": [round(float(v), 3) for v in x],
    }


def inference(rows: list[dict], size: int, window: int) -> dict:
    """Every number of the pre-stated tests (docs/reproduction.md, "Fig. 4 with 16 replicas per arm") and
    their outcomes, on the pooled replicas of each preset (``report.ablation_runs``)."""
    runs = ablation_runs(rows, size)
    smoothed, finals = {}, {}
    for p, group in runs.items():
        rec = pooled_records(group)
        smoothed[p] = {k: smooth(rec[k], window) for k in ("total", "rotation", "total_minus_rotation")}
        finals[p] = {k: v[:, -1] for k, v in smoothed[p].items()}
        finals[p]["greedy"] = pooled_scores(group)
    out = {
        "team_size": size,
        "window": window,
        "family_confidence": FAMILY_CONFIDENCE,
        "runs": {
            p: [{"run": r["run"], "seed": r["seed"], "replicas": r["replicas"]} for r in g] for p, g in runs.items()
        },
        "replicas": {p: len(f["greedy"]) for p, f in finals.items()},
        "episodes": {p: sorted({r["episodes"] for r in g}) for p, g in runs.items()},
        "env_steps": {p: sum(r["env_steps"] for r in g) for p, g in runs.items()},
    }
    for label, p, k in PANELS:
        out[label] = _with_family(finals[p][k])
    for p in finals:
        out[f"final greedy score, {p}"] = _with_family(finals[p]["greedy"])
    total, rot = smoothed["full"]["total"], smoothed["full"]["rotation"]
    E = total.shape[1]
    last_half = lambda c: drawdown(c[E // 2 :])
    # the first window - 1 points average fewer episodes: the fall is measured from the first full window
    fall = lambda c: float(c[window - 1] - c[window - 1 :].min())
    out["(a) stability: the mean curve's largest fall below its running best over the last half"] = mean_curve_ci(
        total, last_half
    )
    out["(b) R_rot's fall from its first value to its minimum"] = mean_curve_ci(rot, fall)
    tail = total[:, 2 * E // 3 :]  # descriptive, as in the 8-replica study: each replica's drop from its best
    out["each replica's drop below its own best of the last third"] = _with_family(tail.max(1) - tail[:, -1])
    diff = {
        c: difference(finals["full"]["total_minus_rotation"], finals["no_rotation"]["total"], confidence=c)
        for c in (CONFIDENCE, FAMILY_CONFIDENCE)
    }
    out["(c) - (d): training return without the rotation term"] = {
        **diff[CONFIDENCE],
        "ci_family": diff[FAMILY_CONFIDENCE]["ci95"],
    }
    out["final greedy score, with - without R_rot"] = difference(
        finals["full"]["greedy"], finals["no_rotation"]["greedy"]
    )
    out["outcomes"] = outcomes(out)
    return out


def outcomes(out: dict) -> dict:
    """The three primary tests' outcomes (docs/reproduction.md), each on its family interval."""
    final_lo, final_hi = out["(a) R_tot with R_rot"]["ci_family"]
    dd_lo, dd_hi = out["(a) stability: the mean curve's largest fall below its running best over the last half"][
        "ci_family"
    ]
    a = (
        HOLDS
        if final_lo > LEVEL and dd_hi < STABLE_FALL
        else FAILS
        if final_hi < LEVEL or dd_lo > STABLE_FALL
        else OPEN
    )
    fall_lo, fall_hi = out["(b) R_rot's fall from its first value to its minimum"]["ci_family"]
    rot_lo, rot_hi = out["(b) R_rot"]["ci_family"]
    b = (
        HOLDS
        if fall_lo > ROTATION_NEAR_0 and -ROTATION_NEAR_0 < rot_lo and rot_hi < ROTATION_NEAR_0
        else FAILS
        if fall_hi < ROTATION_NEAR_0 or rot_hi < -ROTATION_NEAR_0 or rot_lo > ROTATION_NEAR_0
        else OPEN
    )
    d_lo, d_hi = out["(c) - (d): training return without the rotation term"]["ci_family"]
    # an interval inside ±5 does not hold even above 0: an effect under 5 points is not the paper's 20
    within = -ABLATION_MARGIN < d_lo and d_hi < ABLATION_MARGIN
    c = FAILS if d_hi < 0 or within else HOLDS if d_lo > 0 else OPEN
    return {
        "(a) converges to almost 100 and stays stable": a,
        "(b) R_rot first falls, then rises to about 0": b,
        "(c)/(d) without R_rot the reward reaches only about 80 % of the full capacity": c,
    }


def replica_curves(rows: list[dict], size: int, bin_episodes: int) -> list[dict]:
    """Each replica's learning curve in bins of ``bin_episodes`` episodes (the mean of R_tot, R_rot, R_tot −
    R_rot, the score and the episode length over each bin): the data behind every curve statistic, small
    enough to commit."""
    out = []
    for p, group in ablation_runs(rows, size).items():
        for r in group:
            rec = read_records(r["_dir"])
            R, E = rec["total"].shape
            for k in range(R):
                for start in range(0, E, bin_episodes):
                    sl = slice(start, min(start + bin_episodes, E))
                    out.append(
                        {
                            "preset": p,
                            "run": r["run"],
                            "seed": r["seed"],
                            "replica": k,
                            "first_episode": start + 1,
                            "last_episode": sl.stop,
                            **{c: round(float(rec[c][k, sl].mean()), 4) for c in REPLICA_CURVE_COLUMNS},
                        }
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
    ap.add_argument(
        "--bin-episodes",
        type=int,
        default=100,
        help="episodes per bin of each replica's curve in fig4_replica_curves.csv (the paper's window: 100)",
    )
    args = ap.parse_args(argv)
    try:
        rows = training_rows(expand_runs(args.runs), args.window)
        _, curves = ablation(rows, args.size, args.window)
    except (FileNotFoundError, ValueError) as exc:
        print(f"ablation: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "fig4_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(curves[0]))
        w.writeheader()
        w.writerows(r for r in curves if r["episode"] % args.csv_every == 0 or r["episode"] == len(curves))
    result = inference(rows, args.size, args.window)
    (args.out / "fig4_inference.json").write_text(json.dumps(result, indent=2))
    per_replica = replica_curves(rows, args.size, args.bin_episodes)
    with open(args.out / "fig4_replica_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(per_replica[0]))
        w.writeheader()
        w.writerows(per_replica)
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
    for claim, outcome in result["outcomes"].items():
        print(f"{claim}: {outcome}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
