"""The standard error of a mean, defined once for training logs, transfer cells, figures and the report, and
the replica-level interval of a transfer cell.

It sits at the package's top level, below every layer (env → learners → training → evaluation →
analysis), so that each of them imports it without importing a layer above its own.
"""

from __future__ import annotations

import numpy as np
from scipy import stats


def _scalar_or_array(x: np.ndarray):
    return float(x) if x.ndim == 0 else x


def mean_and_se(x, axis: int | None = None):
    """The mean of ``x`` and its standard error s / √n (s the sample standard deviation, ddof = 1).

    ``x`` is anything numpy converts (an array, a list, a CPU torch tensor); the reduction runs over
    ``axis``, or over all values when it is None. Floats come back for a full reduction, arrays otherwise.
    With fewer than two values the standard error is NaN: one value says nothing about the spread, and a
    0 would read as "no uncertainty". With none the mean is NaN too.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size if axis is None else x.shape[axis]
    shape = np.sum(x, axis=axis).shape  # the reduced shape, also for n = 0
    mean = x.mean(axis=axis) if n > 0 else np.full(shape, np.nan)
    se = x.std(axis=axis, ddof=1) / np.sqrt(n) if n > 1 else np.full(shape, np.nan)
    return _scalar_or_array(np.asarray(mean)), _scalar_or_array(np.asarray(se))


def standard_error(x, axis: int | None = None):
    """The standard error of the mean of ``x`` (``mean_and_se``'s second value)."""
    return mean_and_se(x, axis)[1]


def cluster_bootstrap_ci(values, clusters, confidence: float = 0.95, resamples: int = 10_000,
                         seed: int = 0) -> tuple[float, float]:
    """Interval of the mean of ``values`` by a two-stage bootstrap over ``clusters``, expanded for few clusters.

    Each resample draws as many clusters as there are, with replacement, then within each drawn cluster as
    many of its values as it has, with replacement, and takes the mean of all values drawn. The interval so
    carries the spread between clusters (for a transfer cell: its kept replicas, which the episodes share)
    as well as within them; a plain bootstrap over episodes would treat a replica's episodes as independent
    evidence. NaN for fewer than two clusters (one replica says nothing about the spread between replicas).

    With K clusters the plain percentile interval is too narrow (in simulation with K = 5: 86 % coverage at
    a nominal 95 %, against 30 % for a bootstrap over single episodes), so this is Hesterberg's *expanded*
    percentile interval: the percentiles are taken at the level whose normal quantile is
    √(K/(K−1))·t_{K−1}, which restores the nominal coverage (95 % in the same simulation, tests/test_stats.py).
    Written here rather than with ``scipy.stats.bootstrap``, which resamples single observations only.
    """
    x = np.asarray(values, dtype=np.float64)
    labels, which = np.unique(np.asarray(clusters), return_inverse=True)
    K = len(labels)
    if K < 2:
        return (float("nan"), float("nan"))
    order = np.argsort(which, kind="stable")
    x_sorted = x[order]
    size = np.bincount(which, minlength=K)
    start = np.concatenate([[0], np.cumsum(size)[:-1]])
    rng = np.random.default_rng(seed)
    picks = rng.integers(K, size=(resamples, K))                       # [B, K] clusters drawn
    n = size[picks]                                                    # [B, K] values each contributes
    slots = np.arange(size.max())                                      # [L]
    draw = np.floor(rng.random((resamples, K, size.max())) * n[..., None]).astype(np.int64)
    taken = slots < n[..., None]                                       # [B, K, L]: the first n slots count
    drawn = np.where(taken, x_sorted[np.minimum(start[picks][..., None] + draw, len(x) - 1)], 0.0)
    means = drawn.sum(axis=(1, 2)) / n.sum(axis=1)
    t = stats.t.ppf(1 - (1 - confidence) / 2, K - 1)
    tail = stats.norm.cdf(-np.sqrt(K / (K - 1)) * t) * 100            # percent in each tail
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)
