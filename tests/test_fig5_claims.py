"""Fig. 5's claim tests: replica-level intervals over groups of cells, and the verdicts they give."""

import json
import math

import numpy as np
import pytest
from scipy import stats

from boxpush.analysis.fig5_claims import Matrix, claims, group, linear_ci, main
from boxpush.stats import cluster_bootstrap_ci

SIZES = list(range(1, 11))


def synthetic(cell_value, noise=(0.0, 0.1), K=5, episodes=20, seed=0, sizes=SIZES) -> Matrix:
    """A matrix whose kept replica k of row i scores cell_value(p, i, j) + its own offset + noise per cell,
    every replica playing ``episodes`` episodes of every cell."""
    rng = np.random.default_rng(seed)
    P, n = len(noise), len(sizes)
    offset = rng.normal(0, 2, size=(1, n, 1, K))
    value = np.array([[[cell_value(p, i, j) for j in sizes] for i in sizes] for p in noise], float)
    replica_mean = value[..., None] + offset + rng.normal(0, 2, size=(P, n, n, K))
    return Matrix(
        list(noise),
        list(sizes),
        list(sizes),
        replica_mean.mean(-1),
        replica_mean,
        np.full((n, n, K), episodes, dtype=np.int64),
    )


def test_one_cell_interval_is_the_cells_cluster_bootstrap_interval():
    m = synthetic(lambda p, i, j: 60.0)
    rng = np.random.default_rng(1)
    m.replica_episodes[3, 5] = rng.integers(5, 40, size=5)  # unequal clusters in the cell tested
    counts = m.replica_episodes[3, 5]
    m.mean[0, 3, 5] = np.sum(m.replica_mean[0, 3, 5] * counts) / counts.sum()
    episodes = np.repeat(m.replica_mean[0, 3, 5], counts)  # each episode at its replica's mean
    lo, hi = cluster_bootstrap_ci(episodes, np.repeat(np.arange(5), counts))
    got = linear_ci(m, group(m, [(4, 6)], 0))
    assert got["value"] == pytest.approx(episodes.mean())
    assert got["df"] == 4
    assert got["ci95"][0] == pytest.approx(lo, abs=0.05 * (hi - lo))
    assert got["ci95"][1] == pytest.approx(hi, abs=0.05 * (hi - lo))


def test_difference_of_rows_with_equal_clusters_is_welchs_interval():
    m = synthetic(lambda p, i, j: 30.0 if i == 1 else 45.0, noise=(0.0,), sizes=[1, 2])
    a, b = m.replica_mean[0, 1, 0], m.replica_mean[0, 0, 0]  # N_2^1 and N_1^1 per replica
    va, vb = a.var(ddof=1) / 5, b.var(ddof=1) / 5
    df = (va + vb) ** 2 / (va**2 / 4 + vb**2 / 4)
    half = stats.t.ppf(0.975, df) * math.sqrt(va + vb)
    got = linear_ci(m, group(m, [(2, 1)], 0) - group(m, [(1, 1)], 0))
    assert got["value"] == pytest.approx(a.mean() - b.mean())
    assert got["df"] == pytest.approx(df, rel=0.1)
    width = got["ci95"][1] - got["ci95"][0]
    assert width == pytest.approx(2 * half, rel=0.05)


def paper_like(p, i, j):
    """A matrix on which the paper's claims hold, except that the diagonal of i <= 4 sits at 80."""
    drop = (20 - i) if p > 0 else 0
    if j == i:
        v = 80 if i <= 4 else 95
    elif j > i:
        v = 40 if i <= 2 else 50 if i == 3 else (77 if i == 4 else 92)
    elif i >= 8 and j <= 2:
        v = 10
    else:
        v = 70 if i >= 6 else 50 if i == 5 else 30
    return v - drop


def test_verdicts_follow_the_stated_tests():
    verdicts = {c["claim"]: c["verdict"] for c in claims(synthetic(paper_like))}
    assert list(verdicts.values()) == ["partly"] + ["holds"] * 6  # the diagonal of i <= 4 misses 90
    reversed_ = {c["claim"]: c["verdict"] for c in claims(synthetic(lambda p, i, j: 100 - paper_like(p, i, j)))}
    assert [v.split(" (")[0] for v in reversed_.values()] == ["does not hold"] * 7
    assert (
        reversed_["upward transfer (j > i) stays high when i >= 4; i = 1, 2 barely scale up"]
        == "does not hold (only the first half holds)"
    )  # the gap to the own diagonal flips sign too: +3


def test_a_flat_matrix_rarely_passes_a_test():
    """No claim is true of a matrix whose cells all share one mean: each one-sided test passes by chance
    about 2.5 % of the time (0-3 of these 40 matrices, the binomial's range; a test that passes without
    evidence, or an interval too narrow, passes far more often)."""
    passed = np.zeros(7)
    for seed in range(40):
        passed += [
            not c["verdict"].startswith("does not hold") for c in claims(synthetic(lambda p, i, j: 50.0, seed=seed))
        ]
    assert passed.max() <= 3, passed


def test_a_partial_matrix_says_so():
    partial = synthetic(paper_like, sizes=[3, 4, 5, 6])
    results = claims(partial)
    verdicts = [c["verdict"] for c in results]
    assert verdicts[0] == "incomplete (partly on trained sizes 3-6)"  # 5 and 6 reach 90, 3 and 4 do not
    assert all(v.startswith("incomplete") for v in verdicts[:2] + verdicts[3:6])
    assert verdicts[2] == verdicts[6] == "not tested (cells missing from the matrix, or an interval undefined)"
    assert results[0]["numbers"]["reaching_90"] == [5, 6]


def test_command_writes_every_number(tmp_path, capsys):
    m = synthetic(paper_like)
    (tmp_path / "transfer").mkdir()
    data = {
        "protocol": {"noise": m.noise, "train_sizes": m.train_sizes, "test_sizes": m.test_sizes},
        "mean": m.mean.tolist(),
        "replica_mean": m.replica_mean.tolist(),
        "replica_episodes": m.replica_episodes.tolist(),
    }
    (tmp_path / "transfer" / "transfer.json").write_text(json.dumps(data))
    assert main([str(tmp_path)]) == 0
    written = json.loads((tmp_path / "claims.json").read_text())
    assert [c["verdict"] for c in written["claims"]][1:] == ["holds"] * 6
    assert "| upward beats downward |" in capsys.readouterr().out
    del data["replica_mean"]
    (tmp_path / "transfer" / "transfer.json").write_text(json.dumps(data))
    assert main([str(tmp_path)]) == 2
    assert "no per-replica cell means" in capsys.readouterr().err


def test_noise_levels_are_found_by_value_and_a_missing_one_is_not_tested():
    m = synthetic(paper_like)
    order = [1, 0]  # the same matrix with its noise levels listed as [0.1, 0]
    flipped = Matrix(
        [m.noise[k] for k in order],
        m.train_sizes,
        m.test_sizes,
        m.mean[order],
        m.replica_mean[order],
        m.replica_episodes,
    )
    assert [c["verdict"] for c in claims(flipped)] == [c["verdict"] for c in claims(m)]
    one = Matrix([0.0], m.train_sizes, m.test_sizes, m.mean[:1], m.replica_mean[:1], m.replica_episodes)
    verdicts = [c["verdict"] for c in claims(one)]
    assert verdicts[4] == verdicts[5] == "not tested (no noise-0.1 level)"
    assert verdicts[:4] + verdicts[6:] == ["partly"] + ["holds"] * 4


def test_a_replica_without_episodes_in_a_cell_leaves_the_interval_defined():
    m = synthetic(paper_like, episodes=3)
    m.replica_episodes[4, 4, 0] = 0  # replica 0 of i = 5 never played N_5^5
    m.replica_mean[:, 4, 4, 0] = np.nan
    got = linear_ci(m, group(m, [(5, 5)], 0))
    assert all(math.isfinite(b) for b in got["ci95"])
