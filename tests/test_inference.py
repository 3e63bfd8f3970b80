"""boxpush.analysis.inference: bootstrap intervals, the two-group difference and the design's power."""

import math

import numpy as np
import pytest

from boxpush.analysis.inference import bootstrap_ci, difference, holm, min_detectable_effect


@pytest.mark.parametrize("n, d", [(10, 1.3249), (64, 0.4991), (8, 1.5066)])
def test_min_detectable_effect_matches_the_exact_power_tables(n, d):
    # G*Power / statsmodels TTestIndPower: two-sided, alpha 0.05, power 0.8, n per group
    assert min_detectable_effect(n, n) == pytest.approx(d, abs=2e-4)


def test_the_power_of_the_minimal_effect_is_80_percent_by_simulation():
    rng = np.random.default_rng(0)
    from scipy import stats

    d = min_detectable_effect(8, 8)
    a = rng.normal(d, 1, (4000, 8))
    b = rng.normal(0, 1, (4000, 8))
    hits = (stats.ttest_ind(a, b, axis=1).pvalue < 0.05).mean()
    assert hits == pytest.approx(0.8, abs=0.025)


def test_bootstrap_interval_holds_the_mean_and_is_nan_for_one_value():
    x = [3.0, 5.0, 4.0, 8.0, 6.0, 7.0]
    lo, hi = bootstrap_ci(x)
    assert lo < np.mean(x) < hi and hi - lo < np.ptp(x)
    assert all(math.isnan(v) for v in bootstrap_ci([1.0]))


def test_difference_numbers_against_hand_computation():
    a, b = np.array([70, 80, 90, 60, 75, 85, 95, 65.0]), np.array([60, 70, 65, 50, 72, 68, 80, 55.0])
    out = difference(a, b)
    sd = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)
    assert out["difference"] == pytest.approx(12.5)
    assert out["pooled_sd"] == pytest.approx(sd)
    assert out["hedges_g"] == pytest.approx(12.5 / sd * (1 - 3 / (4 * 16 - 9)))
    lo, hi = out["ci95"]
    assert lo < 12.5 < hi
    assert out["min_detectable_difference"] == pytest.approx(min_detectable_effect(8, 8) * sd)
    same = difference(a, a)
    assert same["ci95"][0] < 0 < same["ci95"][1] and same["difference"] == 0


def test_holm_adjustment_against_hand_computation():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> monotone: 0.02, 0.03, 0.06, 0.06
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == [1.0, 1.0]  # capped at 1
    assert holm([0.2]) == [0.2]
