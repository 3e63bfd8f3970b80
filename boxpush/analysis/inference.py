"""Inference over replicas: bootstrap intervals, a two-group difference, its effect size and the design's power.

The unit of replication is a trained replica (one team trained from its own seed); test episodes of one
replica are not independent evidence about the method. Everything here takes one number per replica.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, stats

from ..stats import CONFIDENCE

POWER = 0.8
RESAMPLES = 10_000


def bootstrap_ci(x, confidence: float = CONFIDENCE, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``x`` (NaN for fewer than two values). Percentile, not
    BCa: BCa's jackknife is unstable for the 5-10 replicas these studies have."""
    x = np.asarray(x, float)
    if len(x) < 2:
        return (math.nan, math.nan)
    res = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=confidence,
        n_resamples=RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def difference(a, b, confidence: float = CONFIDENCE, seed: int = 0) -> dict:
    """mean(a) − mean(b) with a percentile bootstrap interval (each group resampled on its own), Welch's
    t-test, Hedges' g, and the smallest true difference this design (len(a), len(b), their pooled SD)
    detects with 80 % power at the 5 % level (two-sided)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    res = stats.bootstrap(
        (a, b),
        lambda x, y: np.mean(x) - np.mean(y),
        confidence_level=confidence,
        n_resamples=RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    n1, n2 = len(a), len(b)
    sd = math.sqrt(((n1 - 1) * a.var(ddof=1) + (n2 - 1) * b.var(ddof=1)) / (n1 + n2 - 2))
    d = (a.mean() - b.mean()) / sd if sd > 0 else math.nan
    g = d * (1 - 3 / (4 * (n1 + n2) - 9))  # Hedges' small-sample correction
    welch = stats.ttest_ind(a, b, equal_var=False)
    d_min = min_detectable_effect(n1, n2)
    return {
        "difference": float(a.mean() - b.mean()),
        "ci95": (float(res.confidence_interval.low), float(res.confidence_interval.high)),
        "welch_t": float(welch.statistic),
        "welch_p": float(welch.pvalue),
        "hedges_g": float(g),
        "pooled_sd": sd,
        "min_detectable_effect_d": d_min,
        "min_detectable_difference": d_min * sd,
        "n": (n1, n2),
    }


def min_detectable_effect(n1: int, n2: int, alpha: float = 0.05, power: float = POWER) -> float:
    """The standardised difference (Cohen's d) that a two-sided two-sample t-test with n1 and n2 replicas
    detects with ``power``: solved on the noncentral t distribution (the exact power, not the normal
    approximation, which is optimistic for small groups)."""
    df = n1 + n2 - 2
    crit = stats.t.ppf(1 - alpha / 2, df)
    scale = math.sqrt(n1 * n2 / (n1 + n2))

    def shortfall(d):
        nc = d * scale
        wrong_side = stats.nct.cdf(-crit, df, nc)  # NaN in scipy's tail for very large nc, where it is 0
        return stats.nct.sf(crit, df, nc) + (0.0 if math.isnan(wrong_side) else wrong_side) - power

    return float(optimize.brentq(shortfall, 1e-6, 10.0))  # d = 10 has power ~1 for any n1, n2 >= 2


def holm(p_values) -> list[float]:
    """Holm's step-down adjustment of a family of p-values (controls the family-wise error rate), in the
    input's order. Written here because scipy offers only the false-discovery-rate adjustments
    (``scipy.stats.false_discovery_control``) and statsmodels is not a dependency."""
    p = np.asarray(p_values, dtype=float)
    order = np.argsort(p)
    adjusted = np.empty_like(p)
    running = 0.0
    for rank, k in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[k]))
        adjusted[k] = running
    return adjusted.tolist()
