"""A sweep's finished runs as rows of one table: per run its team size, C_r, replicas, episodes, env steps,
wall time, final greedy score and the training statistics of its last episodes (what every study reports
first)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..stats import mean_and_se
from ..training.layout import RESULT_FILE
from .curves import read_records, run_info


def training_rows(runs: list[Path], window: int) -> list[dict]:
    rows = []
    for run in runs:
        result_path = run / RESULT_FILE
        if not result_path.exists():
            raise FileNotFoundError(f"{run} has not finished (no result.json)")
        result = json.loads(result_path.read_text())
        info = run_info(run)
        rec = read_records(run)
        last_mean, last_se = mean_and_se(rec["total"][:, -window:].mean(1))
        spin = rec["angular_speed"][:, -window:]  # the box's mean |ω| per episode (NaN: a run from before it)
        rows.append(
            {
                "run": run.name,
                "n_agents": info["n_agents"],
                "rotation": info["rotation"],
                "seed": result.get("seed"),  # (a result from before it was recorded: None)
                "replicas": len(result["final_scores"]),
                "episodes": result["episodes"],
                "env_steps": result["env_steps"],
                "wall_seconds": result.get("wall_seconds_this_session"),
                "final_score_mean": result["final_score_mean"],
                "final_score_se": result["final_score_se"],
                "final_scores": result["final_scores"],
                "final_success_mean": result["final_success_mean"],
                "train_return_last_mean": last_mean,
                "train_return_last_se": last_se,
                "train_score_last_mean": float(rec["score"][:, -window:].mean()),
                "rotation_last_mean": float(rec["rotation"][:, -window:].mean()),  # R_rot per episode
                "length_last_mean": float(rec["length"][:, -window:].mean()),
                "angular_speed_last_mean": float(spin.mean()) if np.isfinite(spin).all() else None,
                "replica_steps_per_second": (
                    replica_steps(result) / result["wall_seconds_this_session"]
                    if result.get("wall_seconds_this_session")
                    else None
                ),
                "_dir": run,
            }
        )
    return sorted(rows, key=lambda r: (r["n_agents"], -r["rotation"]))


def resumed(result: dict) -> bool:
    """Whether a run's ``result.json`` comes from a session that resumed a checkpoint: its wall time and rate
    are then that session's only (results from before ``env_steps_this_session`` are taken as never resumed)."""
    return result.get("env_steps_this_session", result["env_steps"]) < result["env_steps"]


def replica_steps(result: dict) -> int:
    """Replica-steps a run computed in its last session. Results from before finished replicas could retire
    (no ``replica_steps_this_session``) stepped in lockstep: every group step was one step of every replica
    (and results older still, without ``env_steps_this_session``, are taken as never resumed)."""
    if "replica_steps_this_session" in result:
        return result["replica_steps_this_session"]
    return result.get("env_steps_this_session", result["env_steps"]) * len(result["final_scores"])
