"""Sweep summary: one table of every job of a Hydra multirun folder.

Written automatically when a multirun ends (the ``SweepSummary`` callback in ``conf/config.yaml``) and
rebuilt on demand from any sweep folder, also one whose jobs partly failed or are still running:

    python -m boxpush.training.sweep outputs/sweeps/2026-12-13/10-00-00_ab12

It writes ``summary.csv`` and ``summary.json`` into the sweep folder: per job its folder, status
(``finished``, ``unfinished``: a checkpoint but no result yet, or ``failed``: neither, with the job's one-line
``reason`` where it stopped on one), team size, reward
preset and rotation weight, seed, replica count, final greedy score mean ± SE and per replica, and the path
of its final networks. Unfinished and failed jobs are listed too, and named on the console.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from .layout import FAILED_FILE, RESULT_FILE, RUN_FILE

RESULT_KEYS = ("final_score_mean", "final_score_se", "final_scores", "final_success_mean", "env_steps", "networks")
FIELDS = (
    "job",
    "status",
    "reason",
    "n_agents",
    "task",
    "reward",
    "reward_rotation",
    "seed",
    "n_seeds",
    "episodes",
    *RESULT_KEYS,
)


def job_dirs(sweep_dir: Path) -> list[Path]:
    """Every folder below ``sweep_dir`` that holds a job: its own ``run.json``, or Hydra's ``.hydra/config.yaml``
    (a job that failed before training, or one written before run.json existed)."""
    found = {p.parent for p in Path(sweep_dir).glob(f"**/{RUN_FILE}")}
    found |= {p.parent.parent for p in Path(sweep_dir).glob("**/.hydra/config.yaml")}
    return sorted(found)


def finished_jobs(sweeps) -> list[Path]:
    """Every job below the folders ``sweeps`` that finished (wrote its result file), in order."""
    return [j for s in sweeps for j in job_dirs(s) if (j / RESULT_FILE).exists()]


def job_config(job: Path) -> tuple[dict, str]:
    """(configuration, reward preset) of a job: from the run's own ``run.json`` where it has one, since
    Hydra rewrites ``.hydra/`` at every start, also a refused one."""
    # imported here: this module is Hydra's callback, loaded at every start, and run_folder imports torch
    from .run_folder import read_run_file

    run = read_run_file(job)
    if run is not None:
        return run["config"], str(run.get("choices", {}).get("reward", "?"))
    cfg = OmegaConf.to_container(OmegaConf.load(job / ".hydra" / "config.yaml"))
    hydra_file = job / ".hydra" / "hydra.yaml"
    reward = "?"
    if hydra_file.exists():
        reward = OmegaConf.select(OmegaConf.load(hydra_file), "hydra.runtime.choices.reward", default="?")
    return cfg, reward


def job_row(job: Path, sweep_dir: Path) -> dict:
    cfg, reward = job_config(job)
    row = {
        "job": str(job.relative_to(sweep_dir)),
        "n_agents": cfg["env"]["n_agents"],
        "task": cfg.get("task", {}).get("name", "t"),  # a job from before the task layer trained the T
        "reward": reward,
        "reward_rotation": cfg["reward"]["rotation"],
        "seed": cfg["seed"],
        "n_seeds": cfg["train"]["n_seeds"],
        "episodes": cfg["train"]["episodes"],
    }
    result = job / RESULT_FILE
    try:
        r = json.loads(result.read_text()) if result.exists() else None
    except ValueError:  # a result being written or cut short: not finished
        r = None
    if r is not None:
        row.update(
            status="finished",
            **{k: r[k] for k in RESULT_KEYS},
        )
    else:
        row["status"] = "unfinished" if (job / "checkpoint.pt").exists() else "failed"
    failed = job / FAILED_FILE
    if failed.exists() and r is None:
        row["status"], row["reason"] = "failed", failed.read_text().strip()
    return row


def summarize(sweep_dir: Path, quiet: bool = False) -> list[dict]:
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise FileNotFoundError(f"no sweep folder at {sweep_dir}")
    rows = [job_row(j, sweep_dir) for j in job_dirs(sweep_dir)]
    if not rows:
        raise FileNotFoundError(f"{sweep_dir} holds no Hydra job folders (no */.hydra/config.yaml)")
    with open(sweep_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (json.dumps(r[k]) if isinstance(r.get(k), list) else r.get(k, "")) for k in FIELDS})
    (sweep_dir / "summary.json").write_text(json.dumps({"sweep": str(sweep_dir.resolve()), "jobs": rows}, indent=2))
    if not quiet:
        done = [r for r in rows if r["status"] == "finished"]
        print(
            f"boxpush: {len(done)} of {len(rows)} jobs finished; summary in {sweep_dir / 'summary.csv'} and summary.json"
        )
        for r in rows:
            if r["status"] != "finished":
                print(f"  {r['status']}: {r['job']}" + (f": {r['reason']}" if r.get("reason") else ""))
    return rows


class SweepSummary(Callback):
    """Hydra callback: write the summary when a multirun ends (in the launching process)."""

    def on_multirun_end(self, config, **kwargs) -> None:
        try:
            rows = summarize(Path(config.hydra.sweep.dir))
        except (FileNotFoundError, OSError, ValueError) as exc:
            print(f"boxpush: no sweep summary: {exc}", file=sys.stderr)
            return
        if any(r["status"] == "failed" for r in rows):
            sys.exit(1)  # the summary is written; the multirun as a whole did not succeed


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    try:
        summarize(Path(argv[0]))
    except FileNotFoundError as exc:
        print(f"boxpush: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
