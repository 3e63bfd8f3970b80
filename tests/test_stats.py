"""The one standard-error helper: its value, its NaN for fewer than two values, and that every user follows it."""

import math

import numpy as np
import pytest
import torch

from boxpush.stats import mean_and_se, standard_error


def test_standard_error_is_the_sample_sd_over_root_n():
    x = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]  # mean 5, Σ(x - 5)² = 32, s = √(32 / 7)
    m, se = mean_and_se(x)
    assert m == 5.0 and se == pytest.approx(math.sqrt(32 / 7) / math.sqrt(8), rel=1e-12)
    assert isinstance(m, float) and isinstance(se, float)
    assert mean_and_se(torch.tensor(x, dtype=torch.float32)) == pytest.approx((m, se))
    grid = np.array([x, [v * 2 for v in x]]).T  # [8, 2]: along axis 0 each column on its own
    ms, ses = mean_and_se(grid, axis=0)
    assert ms.tolist() == [5.0, 10.0] and ses == pytest.approx([se, 2 * se])
    assert standard_error(grid, axis=1).shape == (8,)


def test_fewer_than_two_values_have_no_standard_error():
    assert mean_and_se([3.5])[0] == 3.5 and math.isnan(mean_and_se([3.5])[1])
    m, se = mean_and_se([])
    assert math.isnan(m) and math.isnan(se)
    ms, ses = mean_and_se(np.array([[1.0, 2.0, 3.0]]), axis=0)  # one replica of a 3-episode curve
    assert ms.tolist() == [1.0, 2.0, 3.0] and np.isnan(ses).all() and ses.shape == (3,)


def test_training_logs_figures_and_report_share_it():
    from boxpush.analysis.curves import curve_stats
    from boxpush.studies import report
    from boxpush.training import logging

    one = torch.tensor([42.0])
    assert logging.mean_and_se(one)[0] == 42.0 and math.isnan(logging.mean_and_se(one)[1])
    assert math.isnan(report.mean_and_se([42.0])[1])
    mean, lo, hi = curve_stats(np.array([[1.0, 2.0, 3.0]]))
    assert mean.tolist() == [1.0, 2.0, 3.0] and np.isnan(lo).all() and np.isnan(hi).all()
    for ci in ("se", "bootstrap"):
        assert np.isnan(curve_stats(np.array([[1.0, 2.0, 3.0]]), ci=ci)[1]).all()


def test_a_one_replica_figure_draws_the_curve_without_a_band(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from boxpush.analysis.curves import curve_stats

    mean, lo, hi = curve_stats(np.array([[1.0, 2.0, 3.0, 4.0]]), window=2)
    fig, ax = plt.subplots()
    ax.plot(np.arange(4), mean)
    band = ax.fill_between(np.arange(4), lo, hi)
    assert len(band.get_paths()) == 0 or all(len(p.vertices) == 0 for p in band.get_paths())
    fig.savefig(tmp_path / "one.png")
    plt.close(fig)


@pytest.mark.parametrize("between_sd, within_sd", [(10.0, 5.0), (0.0, 30.0)])
def test_cluster_bootstrap_covers_the_mean(between_sd, within_sd):
    """Cells of the transfer matrix: 100 episodes drawn over 5 replicas. Whether the replicas' true scores
    differ (between-replica SD 10, within 5) or not (episode noise only), the interval must cover the true
    mean about 95 % of the time; treating the episodes as independent (each its own cluster) covers it far
    less often when replicas differ, which is why the cells use clusters."""
    from boxpush.stats import cluster_bootstrap_ci

    rng = np.random.default_rng(1)
    covered = naive = 0
    trials = 400
    for t in range(trials):
        replica_means = rng.normal(0.0, between_sd, 5)
        replica = rng.integers(0, 5, 100)
        x = rng.normal(replica_means[replica], within_sd)
        low, high = cluster_bootstrap_ci(x, replica, seed=t)
        covered += low <= 0.0 <= high
        low, high = cluster_bootstrap_ci(x, np.arange(100), seed=t)
        naive += low <= 0.0 <= high
    assert 0.91 <= covered / trials <= 0.99, covered / trials
    if between_sd > 0:
        assert naive / trials < 0.6, naive / trials


def test_cluster_bootstrap_of_one_replica_has_no_interval_and_is_reproducible():
    from boxpush.stats import cluster_bootstrap_ci

    assert all(math.isnan(v) for v in cluster_bootstrap_ci([1.0, 2.0, 3.0], [7, 7, 7]))
    x, c = np.arange(12.0), np.repeat([0, 1, 2], 4)
    low, high = cluster_bootstrap_ci(x, c, seed=3)
    assert low < x.mean() < high and (low, high) == cluster_bootstrap_ci(x, c, seed=3)
    # equal cluster sizes: the t-interval over the cluster means (1.5, 5.5, 9.5), up to the bootstrap's noise
    t_half = 4.303 * np.std([1.5, 5.5, 9.5], ddof=1) / np.sqrt(3)
    assert (high - low) / 2 == pytest.approx(t_half, rel=0.05)


def test_tensorboard_gets_no_nan_standard_error_from_a_window_with_one_replica():
    from boxpush.training.logging import Scalars

    class Writer:
        def __init__(self):
            self.tags = {}

        def log_scalar(self, tag, value, step):
            self.tags[tag] = value

    writer = Writer()
    scalars = Scalars(writer, 3, {"score": "score"})
    scalars.add(torch.tensor([0, 2, 2]), {"score": torch.tensor([10.0, 20.0, 40.0])})  # replicas 0 and 2
    scalars.flush(100)
    assert writer.tags == {"train/score": 20.0, "train/score_se": pytest.approx(10.0)}  # means 10 and 30
    writer.tags.clear()
    scalars.add(torch.tensor([1]), {"score": torch.tensor([7.0])})  # one replica left in the window
    scalars.flush(200)
    assert writer.tags == {"train/score": 7.0}
