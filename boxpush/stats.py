"""The standard error of a mean, defined once for training logs, transfer cells, figures and the report.

It sits at the package's top level, below every layer (env → learners → training → evaluation →
analysis), so that each of them imports it without importing a layer above its own.
"""

from __future__ import annotations

import numpy as np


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
