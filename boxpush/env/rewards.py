"""The four reward terms of the paper (Eq. 6–10) as pure functions of consecutive states and contacts.

* distance  R_dis  = (D_old − D_new)·C_d,  D = |box centre − target centre| in px          (Eq. 6)
* rotation  R_rot  = (cos(α₂ − α₁) − offset)·C_r; positive only for |Δα| < acos(0.98) ≈ 11.5° (Eq. 7)
* collision R_col  = C_col (−10) in every step in which the box touches a wall              (Eq. 8)
* goal      R_goal = C_goal·|sin α|·|cos β| in the step in which the box touches the target (Eq. 9)

The *score* is the paper's performance measure: 100·|sin α|·|cos β| at target contact, else 0, whatever the
goal weight. All arrays are float64 / bool numpy ``[B]`` (the env's per-step math is numpy: see geometry).
"""

from __future__ import annotations

import numpy as np

from .geometry import goal_quality
from .schema import RewardConfig

TERMS = ("distance", "rotation", "collision", "goal")


def reward_terms(
    cfg: RewardConfig,
    dist_old: np.ndarray, dist_new: np.ndarray,
    alpha_old: np.ndarray, alpha_new: np.ndarray, beta_new: np.ndarray,
    wall_contact: np.ndarray, target_contact: np.ndarray,
) -> dict[str, np.ndarray]:
    """Each weighted term, their sum ``total`` and the 0–100 ``score``."""
    quality = goal_quality(alpha_new, beta_new)
    terms = {
        "distance": (dist_old - dist_new) * cfg.distance,
        "rotation": (np.cos(alpha_new - alpha_old) - cfg.rotation_offset) * cfg.rotation,
        "collision": wall_contact * cfg.collision,
        "goal": target_contact * (cfg.goal * quality),
    }
    terms["total"] = terms["distance"] + terms["rotation"] + terms["collision"] + terms["goal"]
    terms["score"] = target_contact * (100.0 * quality)
    return terms
