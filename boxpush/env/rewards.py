"""The four reward terms of the paper (Eq. 6–10) as pure functions of consecutive states and contacts.

* distance  R_dis  = (D_old − D_new)·C_d,  D = |box centre − target centre| in px          (Eq. 6)
* rotation  R_rot  = (cos(α₂ − α₁) − offset)·C_r; positive only for |Δα| < acos(0.98) ≈ 11.5° (Eq. 7)
* collision R_col  = C_col (−10) in every step in which the box touches a wall              (Eq. 8)
* goal      R_goal = C_goal·q in the step in which the box touches the target, q the task's goal quality
            (the T's q = |sin α|·|cos β|: Eq. 9; boxpush/env/task.py)

The *score* is the paper's performance measure: 100·q at target contact, else 0, whatever the goal weight. All arrays are float64 / bool numpy ``[B]`` (the env's per-step math is numpy: see geometry).

``TERMS`` names the terms once: the env's info entries, the trainer's episode sums and the columns of
``episodes.csv`` are derived from it, so a new term is its line in :func:`reward_terms`, its name here and
its weight (``RewardConfig``, ``conf/reward/``). The rotation weight C_r is the config key ``reward.rotation``; the files
that users read keep their own names for it (``reward_rotation`` in result.json and sweep summaries,
``rotation_weight`` in evaluate.py's config and transfer.json).
"""

from __future__ import annotations

import numpy as np

from .schema import RewardConfig

TERMS = ("distance", "rotation", "collision", "goal")  # in the order R_tot sums them


def reward_terms(
    cfg: RewardConfig,
    dist_old: np.ndarray,
    dist_new: np.ndarray,
    alpha_old: np.ndarray,
    alpha_new: np.ndarray,
    quality: np.ndarray,
    wall_contact: np.ndarray,
    target_contact: np.ndarray,
) -> dict[str, np.ndarray]:
    """Each weighted term of ``TERMS``, their sum ``total`` and the 0–100 ``score`` (``quality``: the task's
    goal quality of the new state)."""
    terms = {
        "distance": (dist_old - dist_new) * cfg.distance,
        "rotation": (np.cos(alpha_new - alpha_old) - cfg.rotation_offset) * cfg.rotation,
        "collision": wall_contact * cfg.collision,
        "goal": target_contact * (cfg.goal * quality),
    }
    terms["total"] = sum(
        (terms[k] for k in TERMS[1:]), terms[TERMS[0]]
    )  # left to right: float sums depend on the order
    terms["score"] = target_contact * (100.0 * quality)
    return terms
