"""The reward study's numbers: each reward design's final greedy score and episode length at each team size
with intervals over replicas, the pre-stated comparison against the paper's shared reward, learning curves,
and the transfer row (networks trained at one size tested on other team sizes) of each design.

    python -m boxpush.studies.rewards SWEEP [SWEEP ...] --out docs/rewards [--transfer-size 8]

SWEEP folders hold train.py jobs (one per reward preset and team size). Writes into --out: ``study.csv``
(one row per design and size), ``replicas.csv`` (every replica's final score and greedy episode length),
``tests.csv`` (each design minus ``full`` at each size: difference, bootstrap 95 % CI, the pre-stated verdict,
Welch's p, Holm-adjusted), ``leaders.csv`` (at each size, the best design's lead over each other design),
``curves.csv`` / ``curves.png`` (training score per 100-episode bin, mean and 95 % CI over replicas),
``study.png``, and ``transfer_n<size>.csv`` / ``.png``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import torch

from ..analysis.curves import read_records
from ..analysis.inference import bootstrap_ci, difference, holm
from ..training.sweep import job_config
from .tasks import job_summary, study_jobs

BASELINE = "full"  # the paper's reward, which every other design is compared with
BIN = 100  # training episodes per point of the learning curves


def design_summary(job: Path) -> dict:
    row = job_summary(job)
    _, preset = job_config(job)
    row["reward"] = preset
    final = torch.load(job / "final_networks.pt", weights_only=True)
    row["lengths"] = final["final_length"].double().tolist()
    return row


def curve(job: Path, key: str = "score") -> np.ndarray:
    """Each replica's training ``key`` averaged over bins of ``BIN`` episodes, ``[replicas, bins]``."""
    values = read_records(job)[key]
    bins = values.shape[1] // BIN
    return values[:, : bins * BIN].reshape(len(values), bins, BIN).mean(-1)


def ci_of_mean(x: np.ndarray) -> tuple[float, float]:
    return bootstrap_ci(x) if len(x) > 1 else (float("nan"), float("nan"))


MARGIN = 10.0  # points: "equivalent" when the whole interval lies inside ±MARGIN (docs/rewards.md)


def verdict(low: float, high: float, margin: float = MARGIN) -> str:
    """The pre-stated rule of docs/rewards.md on a difference's 95 % interval [low, high]."""
    if low > 0:
        return "better"
    if high < 0:
        return "worse"
    if -margin < low and high < margin:
        return "equivalent"
    return "inconclusive"


def leaders(rows: list[dict]) -> list[dict]:
    """At each size, the design with the highest mean and its lead over each other design, with the
    verdict of the same rule ("better": the lead is resolved)."""
    out = []
    for n in sorted({r["n_agents"] for r in rows}):
        at = [r for r in rows if r["n_agents"] == n]
        best = max(at, key=lambda r: r["final_score_mean"])
        for other in (r for r in at if r is not best):
            d = difference(best["scores"], other["scores"])
            out.append(
                {
                    "n_agents": n,
                    "leader": best["reward"],
                    "over": other["reward"],
                    "lead": d["difference"],
                    "ci95_low": d["ci95"][0],
                    "ci95_high": d["ci95"][1],
                    "verdict": verdict(*d["ci95"]),
                }
            )
    return out


def tests(rows: list[dict]) -> list[dict]:
    """Each design minus the baseline at each size, on the replicas' final greedy scores."""
    out = []
    for r in rows:
        base = next((b for b in rows if b["reward"] == BASELINE and b["n_agents"] == r["n_agents"]), None)
        if base is None or r["reward"] == BASELINE:
            continue
        d = difference(r["scores"], base["scores"])
        out.append(
            {
                "reward": r["reward"],
                "n_agents": r["n_agents"],
                "minus": BASELINE,
                "difference": d["difference"],
                "ci95_low": d["ci95"][0],
                "ci95_high": d["ci95"][1],
                "verdict": verdict(*d["ci95"]),
                "welch_p": d["welch_p"],
                "hedges_g": d["hedges_g"],
                "min_detectable_difference": d["min_detectable_difference"],
                "replicas": f"{d['n'][0]} vs {d['n'][1]}",
            }
        )
    for t, adjusted in zip(out, holm([t["welch_p"] for t in out])):
        t["welch_p_holm"] = adjusted  # over every comparison of the study (docs/rewards.md: the family)
    return out


def figures(rows: list[dict], curves: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    designs = list(dict.fromkeys(r["reward"] for r in rows))
    sizes = sorted({r["n_agents"] for r in rows})
    fig, ax = plt.subplots(figsize=(5.0, 3.4), dpi=120)
    for k, design in enumerate(designs):
        at = [next((r for r in rows if r["reward"] == design and r["n_agents"] == n), None) for n in sizes]
        xs = [n + 0.12 * (k - (len(designs) - 1) / 2) for n, r in zip(sizes, at) if r]
        rs = [r for r in at if r]
        m = [r["final_score_mean"] for r in rs]
        err = [
            [r["final_score_mean"] - r["ci95_low"] for r in rs],
            [r["ci95_high"] - r["final_score_mean"] for r in rs],
        ]
        ax.errorbar(xs, m, yerr=err, marker="o", capsize=3, label=design)
        for x, r in zip(xs, rs):
            ax.scatter([x] * len(r["scores"]), r["scores"], s=5, alpha=0.35, color=f"C{k}")
    ax.set_xticks(sizes)
    ax.set_xlabel("team size n")
    ax.set_ylabel("final greedy score")
    ax.set_ylim(-3, 103)
    ax.set_title("each design's mean over replicas with its 95% CI; dots: the replicas", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "study.png")
    plt.close(fig)

    fig, axes = plt.subplots(1, len(sizes), figsize=(3.2 * len(sizes), 3.0), dpi=120, sharey=True, squeeze=False)
    for ax, n in zip(axes[0], sizes):
        for k, design in enumerate(designs):
            c = curves.get((design, n))
            if c is None or c.shape[1] == 0:  # (a run shorter than one bin)
                continue
            x = (np.arange(c.shape[1]) + 0.5) * BIN
            m = c.mean(0)
            lo, hi = np.array([ci_of_mean(c[:, b]) for b in range(c.shape[1])]).T
            ax.plot(x, m, color=f"C{k}", label=design)
            ax.fill_between(x, lo, hi, color=f"C{k}", alpha=0.2)
        ax.set_title(f"n = {n}", fontsize=9)
        ax.set_xlabel("training episode")
    axes[0][0].set_ylabel(f"training score (mean of {BIN} episodes)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "curves.png")
    plt.close(fig)


def transfer_rows(rows: list[dict], n: int, test_sizes: list[int], episodes: int, out: Path, log=print) -> list[dict]:
    """Every design's networks trained at size n (the best half of the replicas) tested on teams of
    ``test_sizes``, with and without 10 % random actions."""
    from ..evaluation.schema import TransferConfig
    from ..evaluation.transfer import evaluate_rows

    cells = []
    for row in (r for r in rows if r["n_agents"] == n):
        cfg = TransferConfig(sources=[row["job"]], test_sizes=test_sizes, noise=[0.0, 0.1], episodes=episodes)
        res = evaluate_rows(cfg, log=lambda *_: None)
        for p, noise in enumerate(cfg.noise):
            for k, j in enumerate(test_sizes):
                cells.append(
                    {
                        "reward": row["reward"],
                        "train_size": n,
                        "test_size": j,
                        "noise": noise,
                        "kept_replicas": res["protocol"]["top_k"][str(n)],
                        "episodes": episodes,
                        "mean_score": float(res["mean"][p, 0, k]),
                        "ci95_low": float(res["ci95_low"][p, 0, k]),
                        "ci95_high": float(res["ci95_high"][p, 0, k]),
                        "success": float(res["success"][p, 0, k]),
                    }
                )
        log(
            f"  {row['reward']:>10} trained at n = {n}, tested at "
            + ", ".join(
                f"{c['test_size']}: {c['mean_score']:.1f}"
                for c in cells
                if c["reward"] == row["reward"] and c["noise"] == 0
            )
        )
    write_csv(out / f"transfer_n{n}.csv", cells)
    transfer_figure(cells, n, out / f"transfer_n{n}.png")
    return cells


def transfer_figure(cells: list[dict], n: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    designs = list(dict.fromkeys(c["reward"] for c in cells))
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.2), dpi=120, sharey=True)
    for ax, noise in zip(axes, (0.0, 0.1)):
        for k, design in enumerate(designs):
            cs = [c for c in cells if c["reward"] == design and c["noise"] == noise]
            x = [c["test_size"] for c in cs]
            ax.plot(x, [c["mean_score"] for c in cs], marker="o", color=f"C{k}", label=design)
            ax.fill_between(x, [c["ci95_low"] for c in cs], [c["ci95_high"] for c in cs], color=f"C{k}", alpha=0.2)
        ax.set_title(f"trained at n = {n}, {noise:.0%} random actions", fontsize=9)
        ax.set_xlabel("test team size j")
    axes[0].set_ylabel("mean greedy score [95% CI]")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def pivotal_events(n_agents: int, steps: int = 400, batch: int = 64, seed: int = 0) -> dict:
    """How often one agent's push decides a step's episode end, for a team acting at random (as in the first
    episodes of training): among the real steps that touch the target (or a wall), the share of agents
    whose counterfactual world (the same step without that agent's push) touches it too. An agent that is
    not pivotal gets a difference reward of about 0 from that event, whatever the team's reward for it."""
    from ..env import BoxPushEnv

    env = BoxPushEnv(n_agents=n_agents, reward="difference", batch_size=batch, seed=seed)
    seen = {}
    real_step = env.counterfactuals.step

    def observed(*args):  # the counterfactuals' contacts of this step, kept for the count below
        seen["held_back"] = real_step(*args)
        return seen["held_back"]

    env.counterfactuals.step = observed
    gen = torch.Generator().manual_seed(seed)
    td = env.reset()
    same = {"target": [0, 0], "wall": [0, 0]}  # [agents whose world without them touches it too, agents]
    events = {"target": 0, "wall": 0}
    for _ in range(steps):
        td["agents", "action"] = torch.randint(0, 6, (batch, n_agents), generator=gen)
        out, td = env.step_and_maybe_reset(td)
        _, _, wall, target = seen["held_back"]  # [n, B]
        for name, real, without in (("target", out["next", "info", "success"], target), ("wall", out["next", "info", "wall"], wall)):  # fmt: skip
            hit = real.numpy().reshape(-1).astype(bool)
            same[name][0] += int(without[:, hit].sum())
            same[name][1] += int(hit.sum()) * n_agents
            events[name] += int(hit.sum())
    row = {"n_agents": n_agents, "random_steps": steps * batch}
    for name in ("target", "wall"):
        row[f"{name}_contacts"] = events[name]
        row[f"{name}_also_without_agent"] = same[name][0] / max(same[name][1], 1)
    return row


def write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:  # (nothing of this kind yet, e.g. curves of runs shorter than one bin)
        return
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()} for r in rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--transfer-size", type=int, default=8, help="the training size whose transfer rows to test (0: none)"
    )
    ap.add_argument("--transfer-sizes", type=int, nargs="+", default=[2, 4, 6, 8, 10], help="the test team sizes")
    ap.add_argument("--transfer-episodes", type=int, default=40, help="test episodes per transfer cell")
    ap.add_argument(
        "--pivotal",
        type=int,
        nargs="*",
        default=[],
        help="team sizes whose pivotal episode ends to count (random teams)",
    )
    args = ap.parse_args(argv)
    jobs = study_jobs(args.sweeps, args.out)
    if jobs is None:
        return 2
    order = {name: k for k, name in enumerate((BASELINE, "difference", "potential"))}
    rows = sorted(
        (design_summary(j) for j in jobs), key=lambda r: (r["n_agents"], order.get(r["reward"], 9), r["reward"])
    )
    for r in rows:
        lengths = np.array(r["lengths"])
        r["final_length_mean"] = float(lengths.mean())
        r["final_length_ci95_low"], r["final_length_ci95_high"] = ci_of_mean(lengths)
    keep = ["reward", "n_agents", "replicas", "episodes", "eps_steps", "final_score_mean", "ci95_low", "ci95_high",
            "replicas_above_80", "final_success", "final_length_mean", "final_length_ci95_low",
            "final_length_ci95_high", "late_success", "late_wall", "late_timeout", "late_length", "env_steps"]  # fmt: skip
    write_csv(args.out / "study.csv", [{k: r[k] for k in keep} for r in rows])
    write_csv(
        args.out / "replicas.csv",
        [
            {"reward": r["reward"], "n_agents": r["n_agents"], "replica": k, "final_score": s, "final_length": le}
            for r in rows
            for k, (s, le) in enumerate(zip(r["scores"], r["lengths"]))
        ],  # fmt: skip
    )
    comparisons = tests(rows)
    write_csv(args.out / "tests.csv", comparisons)
    leads = leaders(rows)
    write_csv(args.out / "leaders.csv", leads)
    curves = {(r["reward"], r["n_agents"]): curve(Path(r["job"])) for r in rows}
    write_csv(
        args.out / "curves.csv",
        [
            {
                "reward": d,
                "n_agents": n,
                "episode_bin_end": (b + 1) * BIN,
                "mean_score": float(c[:, b].mean()),
                "ci95_low": ci_of_mean(c[:, b])[0],
                "ci95_high": ci_of_mean(c[:, b])[1],
            }
            for (d, n), c in curves.items()
            for b in range(c.shape[1])
        ],  # fmt: skip
    )
    figures(rows, curves, args.out)
    for r in rows:
        print(
            f"{r['reward']:>10} n={r['n_agents']:>2}: score {r['final_score_mean']:5.1f} [{r['ci95_low']:5.1f}, "
            f"{r['ci95_high']:5.1f}], length {r['final_length_mean']:5.1f} over {r['replicas']} replicas"
        )
    for t in comparisons:
        print(
            f"{t['reward']:>10} - {BASELINE} at n={t['n_agents']:>2}: {t['difference']:+6.1f} "
            f"[{t['ci95_low']:+6.1f}, {t['ci95_high']:+6.1f}], Welch p = {t['welch_p']:.3f} (Holm {t['welch_p_holm']:.3f}): {t['verdict']}"
        )
    for t in leads:
        print(
            f"n={t['n_agents']:>2}: {t['leader']} leads {t['over']} by {t['lead']:+5.1f} "
            f"[{t['ci95_low']:+5.1f}, {t['ci95_high']:+5.1f}]: {t['verdict']}"
        )
    if args.pivotal:
        rows_p = [pivotal_events(n) for n in args.pivotal]
        write_csv(args.out / "pivotal.csv", rows_p)
        for r in rows_p:
            print(
                f"n={r['n_agents']:>2}, random team: the world without one agent touches the target too in "
                f"{r['target_also_without_agent']:.0%} of {r['target_contacts']} target contacts, a wall too in "
                f"{r['wall_also_without_agent']:.0%} of {r['wall_contacts']} wall contacts"
            )
    if args.transfer_size and any(r["n_agents"] == args.transfer_size for r in rows):
        print(f"transfer rows of the size-{args.transfer_size} networks ({args.transfer_episodes} episodes per cell):")
        transfer_rows(rows, args.transfer_size, args.transfer_sizes, args.transfer_episodes, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
