"""The four reward terms of the paper (Eq. 6–10) as pure functions of consecutive states and contacts.

* distance  R_dis  = (D_old − D_new)·C_d,  D = |box centre − target centre| in px          (Eq. 6)
* rotation  R_rot  = (cos(α₂ − α₁) − offset)·C_r; positive only for |Δα| < acos(0.98) ≈ 11.5° (Eq. 7)
* collision R_col  = C_col (−10) in every step in which the box touches a wall              (Eq. 8)
* goal      R_goal = C_goal·|sin α|·|cos β| in the step in which the box touches the target (Eq. 9)

The *score* is the paper's performance measure: 100·|sin α|·|cos β| at target contact, else 0, whatever the
goal weight. All tensors are ``[B]``.
"""

from __future__ import annotations

import torch

from .geometry import goal_quality
from .schema import RewardConfig

TERMS = ("distance", "rotation", "collision", "goal")


def reward_terms(
    cfg: RewardConfig,
    dist_old: torch.Tensor, dist_new: torch.Tensor,
    alpha_old: torch.Tensor, alpha_new: torch.Tensor, beta_new: torch.Tensor,
    wall_contact: torch.Tensor, target_contact: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """Each weighted term, their sum ``total`` and the 0–100 ``score``."""
    quality = goal_quality(alpha_new, beta_new)
    terms = {
        "distance": (dist_old - dist_new) * cfg.distance,
        "rotation": (torch.cos(alpha_new - alpha_old) - cfg.rotation_offset) * cfg.rotation,
        "collision": wall_contact.to(dist_new.dtype) * cfg.collision,
        "goal": torch.where(target_contact, cfg.goal * quality, torch.zeros_like(quality)),
    }
    terms["total"] = sum(terms[k] for k in TERMS)
    terms["score"] = torch.where(target_contact, 100.0 * quality, torch.zeros_like(quality))
    return terms
