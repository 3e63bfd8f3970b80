"""The task study's numbers: each task's final greedy score with an interval over replicas, how its training
episodes ended, the task transfer matrix (teams trained on task A tested on task B), and a GIF per task.

    python -m boxpush.studies.tasks SWEEP [SWEEP ...] --out docs/tasks [--transfer-episodes 40]

SWEEP folders hold train.py jobs (one per task and team size, ``result.json`` in each). Writes
``study.csv`` (one row per task and size), ``replicas.csv`` (every replica's final score), ``study.png``,
``transfer_n<size>.csv`` / ``.png`` and ``<task>.gif`` (a greedy episode of the best replica) into --out.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
import torch

from ..stats import cluster_bootstrap_ci
from ..training.checkpoint import load_final
from ..training.layout import EPISODES_FILE, RESULT_FILE, RUN_FILE
from ..training.sweep import finished_jobs

LATE = 0.2  # the share of each replica's training episodes, at its end, whose outcomes the table reports


def interval(values) -> tuple[float, float]:
    """The t-interval of the mean over replicas (one value per replica: the cluster bootstrap's equal-size
    case), cut to 0-100, where a score lies."""
    values = np.asarray(values, dtype=np.float64)
    low, high = cluster_bootstrap_ci(values, np.arange(len(values)))
    return max(low, 0.0), min(high, 100.0)


def study_jobs(sweeps: list[Path], out: Path) -> list[Path] | None:
    """A study report's start: the finished jobs of ``sweeps``, the output folder made, torch on one thread
    (the reports' evaluations are many small forwards); None, after one error line, when none finished."""
    jobs = finished_jobs(sweeps)
    if not jobs:
        print(f"boxpush: error: no finished jobs under {', '.join(map(str, sweeps))}", file=sys.stderr)
        return None
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    return jobs


def job_summary(job: Path) -> dict:
    result = json.loads((job / RESULT_FILE).read_text())
    config = json.loads((job / RUN_FILE).read_text())["config"]
    final = load_final(job)
    scores = np.array(result["final_scores"], dtype=np.float64)
    low, high = interval(scores)
    with open(job / EPISODES_FILE) as f:
        rows = list(csv.DictReader(f))
    late = [r for r in rows if int(r["episode"]) > (1 - LATE) * config["train"]["episodes"]]
    share = lambda ended: float(np.mean([ended(r) for r in late])) if late else float("nan")
    ends = lambda key: share(lambda r: float(r[key]))
    lengths = np.array([float(r["length"]) for r in late]) if late else np.array([np.nan])
    return {
        "task": config["task"]["name"],
        "n_agents": int(config["env"]["n_agents"]),
        "replicas": len(scores),
        "episodes": int(config["train"]["episodes"]),
        "eps_steps": int(config["algo"]["eps_steps"]),
        "final_score_mean": float(scores.mean()),
        "ci95_low": low,
        "ci95_high": high,
        "replicas_above_80": int((scores > 80).sum()),
        "final_success": float(result["final_success_mean"]),
        "final_length": float(final["final_length"].double().mean()),
        "late_success": ends("success"),
        "late_wall": ends("wall"),
        "late_timeout": share(lambda r: float(r["success"]) == 0 and float(r["wall"]) == 0),
        "late_length": float(lengths.mean()),
        "env_steps": int(result["env_steps"]),
        "job": str(job),
        "scores": scores.tolist(),
    }


def study_figure(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted({r["n_agents"] for r in rows})
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    fig, ax = plt.subplots(figsize=(1.4 + 1.1 * len(tasks), 3.6), dpi=120)
    width = 0.8 / len(sizes)
    for k, n in enumerate(sizes):
        for t, task in enumerate(tasks):
            row = next((r for r in rows if r["task"] == task and r["n_agents"] == n), None)
            if row is None:
                continue
            x = t + (k - (len(sizes) - 1) / 2) * width
            ax.bar(x, row["final_score_mean"], width * 0.9, color=f"C{k}", label=f"n = {n}" if t == 0 else None)
            ax.errorbar(
                x,
                row["final_score_mean"],
                yerr=[[row["final_score_mean"] - row["ci95_low"]], [row["ci95_high"] - row["final_score_mean"]]],
                color="k",
                capsize=3,
                lw=1,
            )
            ax.plot([x] * len(row["scores"]), row["scores"], ".", color="0.3", ms=3)
    ax.set_xticks(range(len(tasks)), tasks)
    ax.set_ylim(0, 100)
    ax.set_ylabel("final greedy score")
    ax.set_title("each task's mean over replicas with its 95% CI; dots: the replicas", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def task_transfer(rows: list[dict], n: int, episodes: int, out: Path, log=print) -> list[dict]:
    """Cells (trained on A, tested on B) at team size n, from each A's job, every B of the study."""
    from ..evaluation.schema import TransferConfig
    from ..evaluation.transfer import evaluate_rows

    at_n = [r for r in rows if r["n_agents"] == n]
    tasks = [r["task"] for r in at_n]
    cells = []
    for row in at_n:
        for test in tasks:
            cfg = TransferConfig(sources=[row["job"]], test_sizes=[n], noise=[0.0], episodes=episodes, test_task=test)
            res = evaluate_rows(cfg, log=lambda *_: None)
            cell = {
                "train_task": row["task"],
                "test_task": test,
                "n_agents": n,
                "kept_replicas": res["protocol"]["top_k"][str(n)],
                "episodes": episodes,
                "mean_score": float(res["mean"][0, 0, 0]),
                "ci95_low": float(res["ci95_low"][0, 0, 0]),
                "ci95_high": float(res["ci95_high"][0, 0, 0]),
                "success": float(res["success"][0, 0, 0]),
            }
            cells.append(cell)
            log(f"  trained on {row['task']:>16}, tested on {test:>16}: {cell['mean_score']:5.1f}")
    with open(out / f"transfer_n{n}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(cells[0]))
        w.writeheader()
        w.writerows({k: round(v, 3) if isinstance(v, float) else v for k, v in c.items()} for c in cells)
    transfer_figure(cells, tasks, n, out / f"transfer_n{n}.png")
    return cells


def transfer_figure(cells: list[dict], tasks: list[str], n: int, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.array([[next(c for c in cells if c["train_task"] == a and c["test_task"] == b)["mean_score"]
                      for b in tasks] for a in tasks])  # fmt: skip
    fig, ax = plt.subplots(figsize=(1.6 + 0.9 * len(tasks), 1.2 + 0.8 * len(tasks)), dpi=120)
    im = ax.imshow(grid, cmap="viridis", vmin=0, vmax=100)
    for i, a in enumerate(tasks):
        for j, b in enumerate(tasks):
            c = next(c for c in cells if c["train_task"] == a and c["test_task"] == b)
            ax.text(j, i, f"{c['mean_score']:.0f}\n[{c['ci95_low']:.0f}, {c['ci95_high']:.0f}]", ha="center",
                    va="center", fontsize=6, color="w" if c["mean_score"] < 60 else "k")  # fmt: skip
    ax.set_xticks(range(len(tasks)), tasks, rotation=30, ha="right", fontsize=7)
    ax.set_yticks(range(len(tasks)), tasks, fontsize=7)
    ax.set_xlabel("tested on")
    ax.set_ylabel("trained on")
    ax.set_title(f"task transfer at n = {n}: mean greedy score [95% CI over kept replicas]", fontsize=8)
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--transfer-episodes", type=int, default=40, help="test episodes per transfer cell (0: none)")
    ap.add_argument("--no-videos", action="store_true")
    args = ap.parse_args(argv)
    jobs = study_jobs(args.sweeps, args.out)
    if jobs is None:
        return 2
    rows = sorted((job_summary(j) for j in jobs), key=lambda r: (r["n_agents"], r["task"]))
    columns = [k for k in rows[0] if k not in ("job", "scores")]
    with open(args.out / "study.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        w.writerows({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()} for r in rows)
    with open(args.out / "replicas.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["task", "n_agents", "replica", "final_score"])
        w.writerows([r["task"], r["n_agents"], k, round(s, 3)] for r in rows for k, s in enumerate(r["scores"]))
    study_figure(rows, args.out / "study.png")
    for r in rows:
        print(
            f"{r['task']:>16} n={r['n_agents']}: {r['final_score_mean']:5.1f} [{r['ci95_low']:5.1f}, {r['ci95_high']:5.1f}]"
            f" over {r['replicas']} replicas; late episodes: success {r['late_success']:.0%}, wall {r['late_wall']:.0%},"
            f" time-out {r['late_timeout']:.0%}, length {r['late_length']:.0f}"
        )
    if args.transfer_episodes > 0:
        for n in sorted({r["n_agents"] for r in rows}):
            print(f"task transfer at n = {n} ({args.transfer_episodes} episodes per cell):")
            task_transfer(rows, n, args.transfer_episodes, args.out)
    if not args.no_videos:
        from ..analysis.episode import video

        for r in rows:
            gif = args.out / f"{r['task']}_n{r['n_agents']}.gif"
            for written in video(Path(r["job"]), gif, fps=4, size=240):
                if written.suffix == ".mp4":
                    written.unlink()  # the GIF is what the docs show; the MP4 would double the committed bytes
            print(gif)
    return 0


if __name__ == "__main__":
    sys.exit(main())
