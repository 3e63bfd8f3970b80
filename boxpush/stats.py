"""The standard error of a mean, defined once for training logs, transfer cells, figures and the report, and
the replica-level interval of a transfer cell.

It sits at the package's top level, below every layer (env → learners → training → evaluation →
analysis), so that each of them imports it without importing a layer above its own.
"""

from __future__ import annotations

import numpy as np

CONFIDENCE = 0.95  # the level of every interval boxpush reports (a family of tests widens it: studies/fig5_claims.py)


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


def cluster_bootstrap_ci(
    values, clusters, confidence: float = CONFIDENCE, resamples: int = 4_000, seed: int = 0
) -> tuple[float, float]:
    """Interval of the mean of ``values`` when the values come in ``clusters`` (a transfer cell: its episodes,
    clustered by the kept replica that played them).

    A cluster bootstrap: each resample draws as many clusters as there are, with replacement, keeping each
    drawn cluster's values as they are, and takes the mean of all values drawn (so clusters weigh by their
    size, as in the cell's mean). Its standard deviation over resamples is the standard error of the mean
    between clusters, which already contains the spread within them through the cluster means; resampling
    within clusters as well would count that spread twice. A plain bootstrap over single values would treat
    a replica's episodes as independent evidence. The interval is mean ± t_{K−1} · √(K/(K−1)) · SE: with K
    clusters the bootstrap's SE is low by √((K−1)/K) and normal quantiles are too narrow, and a percentile
    interval expanded to that level would sit in tails too thin to resolve for K ≤ 4. In simulation
    (tests/test_stats.py, K = 5) this covers the true mean 93–97 % of the time both when replicas differ
    and when episode noise dominates, against 30 % for a bootstrap over single episodes. For equal cluster
    sizes it is the t-interval over cluster means. NaN for fewer than two clusters (one replica says nothing
    about the spread between replicas). Written here because ``scipy.stats.bootstrap`` resamples single
    observations only.
    """
    x = np.asarray(values, dtype=np.float64)
    labels, which = np.unique(np.asarray(clusters), return_inverse=True)
    K = len(labels)
    if K < 2:
        return (float("nan"), float("nan"))
    size = np.bincount(which, minlength=K).astype(np.float64)
    total = np.bincount(which, weights=x, minlength=K)
    var = cluster_bootstrap_variance(
        size[None], total[None, None], np.ones((1, 1)), resamples, np.random.default_rng(seed)
    )
    from scipy import stats  # here: importing scipy.stats costs every train.py start about a second

    half = stats.t.ppf(1 - (1 - confidence) / 2, K - 1) * np.sqrt(var)
    centre = x.mean()
    return float(centre - half), float(centre + half)


def cluster_bootstrap_variance(
    count: np.ndarray, total: np.ndarray, weights: np.ndarray, resamples: int, rng: np.random.Generator
) -> float:
    """The cluster-bootstrap variance of Σ weights · cell means over cells that share K clusters (a row of
    a transfer matrix: its kept replicas), scaled by K/(K − 1) for the bootstrap's small-K bias.

    ``count [J, K]``: the values each cluster has in each of J cells; ``total [P, J, K]``: their sums, at P
    levels (noise) that share the counts; ``weights [P, J]``. Each resample draws K clusters with
    replacement, each with all its values in every cell (what :func:`cluster_bootstrap_ci` does for one
    cell, and ``studies/fig5_claims.py`` for a statistic over many rows, one row at a time). NaN when fewer
    than half the resamples define every weighted cell (clusters without values in it)."""
    K = count.shape[-1]
    picks = rng.integers(K, size=(resamples, K))  # [B, K] clusters drawn
    # a resample's sums weigh each cluster by how often it was drawn: two products instead of gathering
    # [J, B, K] copies; the same sums up to float rounding
    rows = np.arange(resamples)[:, None] * K
    drawn = np.bincount((rows + picks).ravel(), minlength=resamples * K).reshape(resamples, K).astype(np.float64)
    c = count @ drawn.T  # [J, B]
    s = total @ drawn.T  # [P, J, B]
    cell = np.divide(s, c, out=np.full(s.shape, np.nan), where=c > 0)
    stat = np.einsum("pj,pjb->b", weights, np.where(weights[..., None] != 0, cell, 0.0))
    # a resample that drew only clusters without a value in a weighted cell leaves it undefined (about
    # K·(1 − 1/K)^M per cell with M values: 1e-9 at M = 100); such resamples are left out
    stat = stat[np.isfinite(stat)]
    if len(stat) < resamples // 2:
        return float("nan")
    return float(stat.var(ddof=1) * K / (K - 1))
