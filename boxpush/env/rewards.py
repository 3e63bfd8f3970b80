"""The four reward terms of the paper (Eq. 6–10) as pure functions of consecutive states and contacts.

* distance  R_dis  = (D_old − D_new)·C_d,  D = |box centre − target centre| in px          (Eq. 6)
* rotation  R_rot  = (cos(α₂ − α₁) − offset)·C_r; positive only for |Δα| < acos(0.98) ≈ 11.5° (Eq. 7)
* collision R_col  = C_col (−10) in every step in which the box touches a wall              (Eq. 8)
* goal      R_goal = C_goal·q in the step in which the box touches the target, q the task's goal quality
            (the T's q = |sin α|·|cos β|: Eq. 9; boxpush/env/task.py)

and two potential-based shaping terms (Ng, Harada & Russell 1999), off in the paper's reward:

* potential_distance     F_d = γ·Φ_d(s') − Φ_d(s),  Φ_d = −w_d·D
* potential_orientation  F_q = γ·Φ_q(s') − Φ_q(s),  Φ_q = w_q·q

with Φ(s') = 0 when s' ends the episode (terminated, not truncated: a time limit is no state of the task, and
the learner bootstraps there), so that for every policy the shaped return is the unshaped one minus Φ(s₀):
the optimal policy cannot change (tests/test_rewards.py checks it on a small MDP). γ is the learner's.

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

TERMS = (
    "distance",
    "rotation",
    "collision",
    "goal",
    "potential_distance",
    "potential_orientation",
)  # R_tot sums them in this order
POTENTIALS = {"potential_distance": "distance", "potential_orientation": "orientation"}  # term -> its Φ


def shaping(phi_old: np.ndarray, phi_new: np.ndarray, terminated: np.ndarray, gamma: float) -> np.ndarray:
    """F = γ·Φ(s') − Φ(s), with Φ(s') taken as 0 where s' is terminal."""
    return gamma * np.where(terminated, 0.0, phi_new) - phi_old


def potentials(cfg: RewardConfig, dist: np.ndarray, quality: np.ndarray) -> dict[str, np.ndarray]:
    """Φ of each shaping term at states with box-to-target distance ``dist`` and goal quality ``quality``."""
    return {
        "potential_distance": -cfg.potential_distance * dist,
        "potential_orientation": cfg.potential_orientation * quality,
    }


def reward_terms(
    cfg: RewardConfig,
    dist_old: np.ndarray,
    dist_new: np.ndarray,
    alpha_old: np.ndarray,
    alpha_new: np.ndarray,
    quality: np.ndarray,
    wall_contact: np.ndarray,
    target_contact: np.ndarray,
    quality_old: np.ndarray | None = None,
    terminated: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Each weighted term of ``TERMS``, their sum ``total`` and the 0–100 ``score`` (``quality``: the task's
    goal quality of the new state; ``quality_old`` that of the old one and ``terminated`` whether the new
    state ends the episode, both needed only by the shaping terms)."""
    terms = {
        "distance": (dist_old - dist_new) * cfg.distance,
        "rotation": (np.cos(alpha_new - alpha_old) - cfg.rotation_offset) * cfg.rotation,
        "collision": wall_contact * cfg.collision,
        "goal": target_contact * (cfg.goal * quality),
    }
    if cfg.shaped:
        if quality_old is None or terminated is None or cfg.shaping_gamma is None:
            raise ValueError("shaping needs the old goal quality, the terminated flags and reward.shaping_gamma")
        old, new = potentials(cfg, dist_old, quality_old), potentials(cfg, dist_new, quality)
        terms.update({k: shaping(old[k], new[k], terminated, cfg.shaping_gamma) for k in POTENTIALS})
    else:
        zero = np.zeros(np.broadcast_shapes(np.shape(dist_new), np.shape(quality)))
        terms.update({k: zero for k in POTENTIALS})
    terms["total"] = sum(
        (terms[k] for k in TERMS[1:]), terms[TERMS[0]]
    )  # left to right: float sums depend on the order
    terms["score"] = target_contact * (100.0 * quality)
    return terms
