"""The numbers behind ``docs/reproduction.md``: each of the paper's claims measured on finished sweeps.

    python -m boxpush.studies.report --runs SWEEP [SWEEP ...] [--ablation SWEEP] --transfer TRANSFER_DIR --out DIR

Reads the training runs of the sweeps (``episodes.csv``, ``result.json``) and one ``evaluate.py`` output
folder (``transfer.json``; trained with R_rot), and writes into ``--out``:

* ``training_summary.csv``: per run: team size, C_r, replicas, episodes, env steps, wall time, final greedy
  score (mean ± SE over replicas) and the training return of the last ``--window`` episodes;
* ``fig4_curves.csv``: the Fig. 4 curves of the ablation size (default n = 8): per episode and preset, the
  mean over replicas of the ``--window``-episode moving average of R_tot, R_rot and R_tot − R_rot, with SE;
* ``claims.json``: every number the report quotes: ``training`` (the rows above), ``ablation`` (``ablation``:
  the Fig. 4 quantities per preset and the Welch tests) and ``transfer`` (``transfer_claims``: the diagonal,
  upward and downward means, noise drops); docs/reproduction.md sets each beside the paper's claim;

and prints them as Markdown tables. Standard errors are over replicas for training numbers and over test
episodes for transfer cells (as ``evaluate.py`` reports them); a mean over several cells carries the
pooled SE sqrt(Σ se²) / cells. Cells share the kept networks of their row (and both noise levels the same
sampled teams), so these episode-level SEs understate the uncertainty between trained replicas.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy import stats

from ..analysis.cli import expand_runs
from ..analysis.curves import read_records, smooth
from ..analysis.runs import training_rows
from ..stats import mean_and_se, standard_error


def ablation_runs(rows: list[dict], size: int) -> dict[str, list[dict]]:
    """The runs of team size ``size`` with C_r > 0 ("full") and with C_r = 0 ("no_rotation"). A preset may
    have several runs, each with its own seed, whose replicas are pooled (a study trained in parts); two runs
    of one preset with the same seed would hold the same replicas twice and are refused."""
    out = {
        "full": [r for r in rows if r["n_agents"] == size and r["rotation"] > 0],
        "no_rotation": [r for r in rows if r["n_agents"] == size and r["rotation"] == 0],
    }
    if not out["full"] or not out["no_rotation"]:
        raise ValueError(
            f"the ablation needs a run of n={size} with R_rot and one without; "
            f"found {len(out['full'])} and {len(out['no_rotation'])}"
        )
    for preset, runs in out.items():
        if len(runs) == 1:
            continue
        names = ", ".join(r["run"] for r in runs)
        seeds = [r["seed"] for r in runs]
        if None in seeds or len(set(seeds)) < len(seeds):
            raise ValueError(
                f"the {preset} runs of n={size} ({names}) have seeds {seeds}: "
                "runs pooled into one preset need distinct recorded seeds"
            )
        for key in ("rotation", "episodes", "replicas"):  # parts of one study: alike but for the seed
            if len({r[key] for r in runs}) > 1:
                raise ValueError(
                    f"the {preset} runs of n={size} ({names}) differ in {key} ({[r[key] for r in runs]}): "
                    "only parts of one study, alike but for the seed, are pooled"
                )
    return out


def pooled_records(runs: list[dict]) -> dict[str, np.ndarray]:
    """The episode records ``[R, E]`` of several runs' replicas, one after another (E: the shortest run's)."""
    recs = [read_records(r["_dir"]) for r in runs]
    E = min(rec["total"].shape[1] for rec in recs)
    return {k: np.concatenate([rec[k][:, :E] for rec in recs]) for k in recs[0]}


def pooled_scores(runs: list[dict]) -> np.ndarray:
    """Every replica's final greedy score, in the order of :func:`pooled_records`."""
    return np.concatenate([np.asarray(r["final_scores"], float) for r in runs])


def ablation(rows: list[dict], size: int, window: int) -> tuple[dict, list[dict]]:
    """Fig. 4 numbers and curves for team size ``size``: the runs with C_r > 0 and those with C_r = 0
    (:func:`ablation_runs`)."""
    run_rows = ablation_runs(rows, size)
    recs = {p: pooled_records(runs) for p, runs in run_rows.items()}
    E = min(r["total"].shape[1] for r in recs.values())
    if E < max(window, 4):
        raise ValueError(f"the ablation runs have {E} episodes, fewer than the window ({window}) or 4")
    out: dict = {"team_size": size, "window": window, "episodes": E}
    curve = {}  # (preset, term) -> (mean, SE) per episode: the data behind fig4_curves.csv
    smoothed = {
        p: {k: smooth(rec[k][:, :E], window) for k in ("total", "rotation", "total_minus_rotation")}
        for p, rec in recs.items()
    }
    for p, s in smoothed.items():
        R = s["total"].shape[0]
        q = {}
        for k, v in s.items():
            m = v.mean(0)
            se = standard_error(v, axis=0)
            full = m[window - 1 :]  # the first window - 1 points average fewer episodes: left out of min/argmin
            q[k] = {
                "final": mean_and_se(v[:, -1]),
                "min": float(full.min()),
                "argmin_episode": int(full.argmin()) + window,
                "at_quarters": [float(m[int(E * f) - 1]) for f in (0.25, 0.5, 0.75, 1.0)],
                "first": float(m[window - 1]),
            }
            curve[p, k] = (m, se)
        # stability: how far each replica's curve falls below its own best in the last third of training
        tail = s["total"][:, 2 * E // 3 :]
        q["last_third_drop"] = mean_and_se(tail.max(1) - tail[:, -1])
        q["replicas"] = R
        out[p] = q
    greedy = {p: pooled_scores(runs) for p, runs in run_rows.items()}
    for p, scores in greedy.items():
        out[p]["final_greedy"] = mean_and_se(scores)
    fr = lambda p, k: smoothed[p][k][:, -1]
    out["welch_total_minus_rotation_vs_no_rotation"] = _welch(
        fr("full", "total_minus_rotation"), fr("no_rotation", "total")
    )
    out["welch_final_greedy"] = _welch(greedy["full"], greedy["no_rotation"])
    out["ratio_no_rotation_to_full"] = float(
        fr("no_rotation", "total").mean() / fr("full", "total_minus_rotation").mean()
    )
    curves = []
    for e in range(E):
        row = {"episode": e + 1}
        for (p, k), (m, se) in curve.items():
            row[f"{p}_{k}_mean"], row[f"{p}_{k}_se"] = round(float(m[e]), 4), round(float(se[e]), 4)
        curves.append(row)
    return out, curves


def _welch(a, b) -> dict:
    t = stats.ttest_ind(np.asarray(a, float), np.asarray(b, float), equal_var=False)
    return {"t": float(t.statistic), "p": float(t.pvalue)}


def pooled(cells: list[tuple[float, float]]) -> tuple[float, float] | None:
    if not cells:  # e.g. no upward cells from i >= 4 in a matrix of sizes 1-3
        return None
    m = float(np.mean([c[0] for c in cells]))
    return m, float(math.sqrt(sum(c[1] ** 2 for c in cells)) / len(cells))


def transfer_claims(path: Path) -> dict:
    data = json.loads((path / "transfer.json").read_text())
    proto = data["protocol"]
    I, J, P = proto["train_sizes"], proto["test_sizes"], proto["noise"]
    mean, se = np.array(data["mean"], float), np.array(data["se"], float)  # [noise, i, j]; null (one value): NaN
    cell = lambda k, i, j: (float(mean[k, I.index(i), J.index(j)]), float(se[k, I.index(i), J.index(j)]))
    out = {
        "noise": P,
        "train_sizes": I,
        "test_sizes": J,
        "episodes": proto["episodes"],
        "top_k": proto["top_k"],
        "replicas_available": proto["replicas_available"],
    }
    for k, p in enumerate(P):
        q = {}
        q["diagonal"] = {i: cell(k, i, i) for i in I if i in J}
        diag = [v[0] for v in q["diagonal"].values()]
        q["diagonal_above_90"] = int(sum(d > 90 for d in diag))
        q["diagonal_1_4"] = pooled([q["diagonal"][i] for i in I if i <= 4 and i in J])
        q["diagonal_5_10"] = pooled([q["diagonal"][i] for i in I if i >= 5 and i in J])
        up = [cell(k, i, j) for i in I for j in J if j > i]
        down = [cell(k, i, j) for i in I for j in J if j < i]
        q["upward"], q["downward"] = pooled(up), pooled(down)
        q["upward_from"] = {i: pooled([cell(k, i, j) for j in J if j > i]) for i in I if any(j > i for j in J)}
        q["downward_from"] = {i: pooled([cell(k, i, j) for j in J if j < i]) for i in I if any(j < i for j in J)}
        q["upward_i_ge_4"] = pooled([cell(k, i, j) for i in I for j in J if j > i and i >= 4])
        q["upward_i_le_2"] = pooled([cell(k, i, j) for i in I for j in J if j > i and i <= 2])
        q["downward_i_5_10"] = pooled([cell(k, i, j) for i in I for j in J if j < i and 5 <= i <= 10])
        q["downward_i_2_5"] = pooled([cell(k, i, j) for i in I for j in J if j < i and 2 <= i <= 5])
        q["to_small_teams_j_le_2_from_i_ge_8"] = pooled([cell(k, i, j) for i in I for j in J if j <= 2 and i >= 8])
        out[f"noise_{p:g}"] = q
    if len(P) >= 2:
        a, b = f"noise_{P[0]:g}", f"noise_{P[-1]:g}"
        drop = {i: out[a]["diagonal"][i][0] - out[b]["diagonal"][i][0] for i in out[a]["diagonal"]}
        rows_drop = {
            i: float(np.mean([mean[0, I.index(i), J.index(j)] - mean[-1, I.index(i), J.index(j)] for j in J]))
            for i in I
        }
        out["noise_drop_diagonal"] = drop
        out["noise_drop_row_mean"] = rows_drop
        rho = stats.spearmanr(list(rows_drop.keys()), list(rows_drop.values()))
        out["noise_drop_vs_team_size_spearman"] = {"rho": float(rho.statistic), "p": float(rho.pvalue)}
        rho = stats.spearmanr(list(drop.keys()), list(drop.values()))
        out["noise_drop_diagonal_vs_team_size_spearman"] = {"rho": float(rho.statistic), "p": float(rho.pvalue)}
    return out


def fmt(ms, digits: int = 1) -> str:
    if ms is None:
        return "n/a"
    m, s = ms
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m boxpush.studies.report",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--runs", nargs="+", required=True, help="sweep or run folders of the training runs")
    ap.add_argument("--transfer", type=Path, default=None, help="an evaluate.py output folder (transfer.json)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--ablation",
        nargs="+",
        default=None,
        help="sweep or run folders of the Fig. 4 ablation (default: among --runs)",
    )
    ap.add_argument("--ablation-size", type=int, default=8)
    ap.add_argument("--window", type=int, default=100, help="episodes in the moving average / final window")
    args = ap.parse_args(argv)
    try:
        rows = training_rows(expand_runs(args.runs), args.window)
        abl_rows = rows if args.ablation is None else training_rows(expand_runs(args.ablation), args.window)
        abl, curves = ablation(abl_rows, args.ablation_size, args.window)
        claims = {"training": [{k: v for k, v in r.items() if k != "_dir"} for r in rows], "ablation": abl}
        if args.transfer is not None:
            claims["transfer"] = transfer_claims(args.transfer)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    fields = [k for k in rows[0] if k != "_dir"]
    with open(args.out / "training_summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows({k: v for k, v in r.items() if k != "_dir"} for r in rows)
    with open(args.out / "fig4_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(curves[0]))
        w.writeheader()
        w.writerows(curves)
    (args.out / "claims.json").write_text(json.dumps(claims, indent=1, default=float) + "\n")

    print(
        "| n | C_r | replicas | episodes | env steps | wall | replica-steps/s | final greedy score | training return (last window) | episode length (last window) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        wall = f"{r['wall_seconds'] / 60:.1f} min" if r["wall_seconds"] else "?"
        rate = f"{r['replica_steps_per_second']:,.0f}" if r["replica_steps_per_second"] else "?"
        print(
            f"| {r['n_agents']} | {r['rotation']:g} | {r['replicas']} | {r['episodes']} | {r['env_steps']:,} | {wall} | {rate} | "
            f"{fmt((r['final_score_mean'], r['final_score_se']))} | {fmt((r['train_return_last_mean'], r['train_return_last_se']))} | "
            f"{r['length_last_mean']:.1f} |"
        )
    print(f"\nablation n={abl['team_size']} (moving average over {abl['window']} episodes, SE over replicas):")
    for p in ("full", "no_rotation"):
        q = abl[p]
        print(
            f"  {p}: R={q['replicas']} R_tot final {fmt(q['total']['final'])}, at 25/50/75/100 %: "
            f"{', '.join(f'{v:.1f}' for v in q['total']['at_quarters'])}; R_tot - R_rot final {fmt(q['total_minus_rotation']['final'])}; "
            f"R_rot first {q['rotation']['first']:.2f}, min {q['rotation']['min']:.2f} at episode {q['rotation']['argmin_episode']}, "
            f"final {fmt(q['rotation']['final'], 3)}; last-third drop {fmt(q['last_third_drop'])}; final greedy {fmt(q['final_greedy'])}"
        )
    print(
        f"  no_rotation / (full R_tot - R_rot) = {abl['ratio_no_rotation_to_full']:.2f}; Welch t-test "
        f"return p = {abl['welch_total_minus_rotation_vs_no_rotation']['p']:.3f}, greedy score p = {abl['welch_final_greedy']['p']:.3f}"
    )
    if "transfer" in claims:
        t = claims["transfer"]
        for p in t["noise"]:
            q = t[f"noise_{p:g}"]
            print(
                f"\ntransfer, noise {p:g}: diagonal " + ", ".join(f"{i}: {v[0]:.0f}" for i, v in q["diagonal"].items())
            )
            print(
                f"  diagonal > 90: {q['diagonal_above_90']} of {len(q['diagonal'])}; i=1-4 {fmt(q['diagonal_1_4'])}, i=5-10 {fmt(q['diagonal_5_10'])}"
            )
            print(
                f"  upward {fmt(q['upward'])} vs downward {fmt(q['downward'])}; upward i>=4 {fmt(q['upward_i_ge_4'])}, i<=2 {fmt(q['upward_i_le_2'])}; "
                f"downward i=5-10 {fmt(q['downward_i_5_10'])}, i=2-5 {fmt(q['downward_i_2_5'])}; i>=8 to j<=2 {fmt(q['to_small_teams_j_le_2_from_i_ge_8'])}"
            )
        if "noise_drop_row_mean" in t:
            print(
                "  noise drop (row mean over j) by i: "
                + ", ".join(f"{i}: {v:.1f}" for i, v in t["noise_drop_row_mean"].items())
                + f"; Spearman rho = {t['noise_drop_vs_team_size_spearman']['rho']:.2f} (p = {t['noise_drop_vs_team_size_spearman']['p']:.3f})"
            )
            d = t["noise_drop_diagonal_vs_team_size_spearman"]
            print(
                "  noise drop on the diagonal (same size) by i: "
                + ", ".join(f"{i}: {v:.1f}" for i, v in t["noise_drop_diagonal"].items())
                + f"; Spearman rho = {d['rho']:.2f} (p = {d['p']:.3f})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
