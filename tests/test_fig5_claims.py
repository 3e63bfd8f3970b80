"""Fig. 5's claim tests: replica-level intervals over groups of cells, and the verdicts they give."""

import json
import math

import numpy as np
import pytest
from scipy import stats

from boxpush.stats import cluster_bootstrap_ci
from boxpush.studies.fig5_claims import (
    FAMILY_CONFIDENCE,
    Matrix,
    claims,
    diagonal_matrix,
    group,
    linear_ci,
    main,
    transfer_model_weights,
)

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


def noisy_diagonal(cell_value, seed=0, K=5) -> Matrix:
    """The diagonal of ``synthetic(cell_value)`` at noise 0 and 0.3, as diagonal_matrix assembles it."""
    m = synthetic(cell_value, noise=(0.0, 0.3), seed=seed, K=K)
    off = ~np.eye(len(SIZES), dtype=bool)
    m.mean[:, off] = np.nan
    m.replica_mean[:, off] = np.nan
    m.replica_episodes[off] = 0
    return m


def test_outcomes_follow_the_stated_tests():
    """On matrices of 10 kept replicas per row: the margins (±5, ±10 points) are a few family half-widths."""
    verdicts = [c["verdict"] for c in claims(synthetic(paper_like, K=10), noisy_diagonal(paper_like, K=10))]
    assert verdicts == ["does not hold"] + ["holds"] * 6  # the diagonal of i <= 4 lies wholly below 90
    flipped = lambda p, i, j: 100 - paper_like(p, i, j)  # every claim's opposite (and the noise drop's)
    assert [c["verdict"] for c in claims(synthetic(flipped, K=10), noisy_diagonal(flipped, K=10))] == [
        "does not hold"
    ] * 7
    # equivalence: a diagonal flat at 96 lies above 90 and has no rise (within ±5: does not hold); noise that
    # costs every size the same has a slope within ±0.5 (does not hold)
    flat_diagonal = lambda p, i, j: 96.0 - 6 * (p > 0) if j == i else paper_like(p, i, j)
    flat = {c["claim"]: c for c in claims(synthetic(flat_diagonal, K=10), noisy_diagonal(flat_diagonal, K=10))}
    assert flat["N_i^i rises with i and plateaus from about i = 5"]["verdict"] == "does not hold"
    assert flat["same-size score N_i^i above 90"]["verdict"] == "holds"
    assert flat["larger teams resist random actions better"]["verdict"] == "does not hold"
    # the outcome is read from the family's Bonferroni interval, wider than the 95 % one
    rise = flat["N_i^i rises with i and plateaus from about i = 5"]["numbers"]["rise"]
    lo95, hi95 = rise["ci95"]
    lo, hi = rise["ci_family"]
    assert FAMILY_CONFIDENCE == pytest.approx(1 - 0.05 / 7)
    assert lo < lo95 and hi > hi95
    half95 = stats.t.ppf(0.975, rise["df"]) * rise["se"]
    assert (hi - lo) / (hi95 - lo95) == pytest.approx(stats.t.ppf(1 - 0.05 / 14, rise["df"]) * rise["se"] / half95)


def test_a_flat_matrix_rarely_passes_a_test():
    """No claim is true of a matrix whose cells all share one mean: a claim should hold by chance at most
    about 0.4 % of the time (the family's one-sided level; 0-3 of these 40 matrices for all seven; a test
    that passes without evidence, or an interval too narrow, passes far more often)."""
    passed = np.zeros(7)
    for seed in range(40):
        same = lambda p, i, j: 50.0
        passed += [c["verdict"] == "holds" for c in claims(synthetic(same, seed=seed), noisy_diagonal(same, seed))]
    assert passed.sum() <= 3, passed


def test_a_partial_matrix_says_so():
    partial = synthetic(paper_like, sizes=[3, 4, 5, 6])
    results = claims(partial)
    verdicts = [c["verdict"] for c in results]
    assert verdicts[0] == "incomplete (does not hold on trained sizes 3-6)"  # 3 and 4 lie below 90
    assert verdicts[3].startswith("incomplete") and verdicts[4].startswith("incomplete")
    # the plateau (i = 8-10), the upward rows i <= 2 and the rows i >= 8 are not in the matrix
    assert (
        verdicts[1]
        == verdicts[2]
        == verdicts[6]
        == ("not tested (cells missing from the matrix, or an interval undefined)")
    )
    assert verdicts[5] == "not tested (no diagonal at noise 0 and 0.3)"
    assert results[0]["numbers"]["lower_bound_above_90"] == [5, 6]


def transfer_json(m: Matrix) -> dict:
    return {
        "protocol": {"noise": m.noise, "train_sizes": m.train_sizes, "test_sizes": m.test_sizes},
        "mean": np.where(np.isnan(m.mean), None, m.mean).tolist(),
        "replica_mean": np.where(np.isnan(m.replica_mean), None, m.replica_mean).tolist(),
        "replica_episodes": m.replica_episodes.tolist(),
    }


def test_command_writes_every_number(tmp_path, capsys):
    m = synthetic(paper_like, K=10)
    (tmp_path / "transfer").mkdir()
    data = transfer_json(m)
    (tmp_path / "transfer" / "transfer.json").write_text(json.dumps(data))
    diagonal = noisy_diagonal(paper_like, K=10)
    for a, i in enumerate(SIZES):  # one file per size, as fig5-report writes them
        one = Matrix(
            diagonal.noise,
            [i],
            [i],
            diagonal.mean[:, a : a + 1, a : a + 1],
            diagonal.replica_mean[:, a : a + 1, a : a + 1],
            diagonal.replica_episodes[a : a + 1, a : a + 1],
        )
        (tmp_path / "noise_diagonal" / f"n{i}").mkdir(parents=True)
        (tmp_path / "noise_diagonal" / f"n{i}" / "transfer.json").write_text(json.dumps(transfer_json(one)))
    assembled = diagonal_matrix(tmp_path / "noise_diagonal")
    assert np.allclose(assembled.mean, diagonal.mean, equal_nan=True)
    assert main([str(tmp_path)]) == 0
    written = json.loads((tmp_path / "claims.json").read_text())
    assert [c["verdict"] for c in written["claims"]] == ["does not hold"] + ["holds"] * 6
    assert written["family_confidence"] == pytest.approx(1 - 0.05 / 7)
    out = capsys.readouterr().out
    assert "| upward beats downward |" in out and "Exploratory" in out and "row 9 at j <= 2 minus rows 3-7" in out
    del data["replica_mean"]
    (tmp_path / "transfer" / "transfer.json").write_text(json.dumps(data))
    assert main([str(tmp_path)]) == 2
    assert "no per-replica cell means" in capsys.readouterr().err


def test_noise_levels_are_found_by_value_and_a_missing_one_is_not_tested():
    m = synthetic(paper_like, K=10)
    order = [1, 0]  # the same matrix with its noise levels listed as [0.1, 0]
    flipped = Matrix(
        [m.noise[k] for k in order],
        m.train_sizes,
        m.test_sizes,
        m.mean[order],
        m.replica_mean[order],
        m.replica_episodes,
    )
    diagonal = noisy_diagonal(paper_like, K=10)
    assert [c["verdict"] for c in claims(flipped, diagonal)] == [c["verdict"] for c in claims(m, diagonal)]
    one = Matrix([0.0], m.train_sizes, m.test_sizes, m.mean[:1], m.replica_mean[:1], m.replica_episodes)
    verdicts = [c["verdict"] for c in claims(one, diagonal)]
    assert verdicts == ["does not hold"] + ["holds"] * 6  # every primary test is at noise 0 or on the diagonal
    assert "noise 0.1" not in claims(one, diagonal)[4]["numbers"]["upward_minus_downward"]
    assert claims(one)[5]["verdict"] == "not tested (no diagonal at noise 0 and 0.3)"


def test_a_replica_without_episodes_in_a_cell_leaves_the_interval_defined():
    m = synthetic(paper_like, episodes=3)
    m.replica_episodes[4, 4, 0] = 0  # replica 0 of i = 5 never played N_5^5
    m.replica_mean[:, 4, 4, 0] = np.nan
    got = linear_ci(m, group(m, [(5, 5)], 0))
    assert all(math.isfinite(b) for b in got["ci95"])


def test_transfer_model_recovers_a_linear_matrix_and_controls_the_cell_mix():
    """On cells that follow the model exactly, its coefficients come back; on a matrix where direction does
    nothing but scores rise with i, the raw upward-minus-downward contrast is biased by the cell mix (upward
    cells have small i) and the model's direction term is not."""
    exact = lambda p, i, j: 50 + 20 * (j > i) - 5 * abs(i - j) + 3 * (j > i) * abs(i - j) + 2 * i
    m = synthetic(exact, noise=(0.0,), K=6)
    m.replica_mean[:] = (
        m.replica_mean.mean(-1, keepdims=True) * 0
        + np.array([[[exact(0, i, j) for j in SIZES] for i in SIZES]], float)[..., None]
    )  # no replica spread: every statistic is exact
    m = Matrix(m.noise, m.train_sizes, m.test_sizes, m.replica_mean.mean(-1), m.replica_mean, m.replica_episodes)
    w = transfer_model_weights(m, 0)
    coef = {k.split(": ", 1)[1]: float(np.sum(v * m.mean)) for k, v in w.items()}
    assert coef["upward minus downward at the mean distance |i - j| and equal i"] == pytest.approx(
        20 + 3 * np.mean([abs(i - j) for i in SIZES for j in SIZES if i != j])  # at the mean distance
    )
    assert coef["per unit of distance |i - j| (downward)"] == pytest.approx(-5)
    assert coef["upward's extra change per unit of distance"] == pytest.approx(3)
    assert coef["per added training agent i (at equal direction and distance)"] == pytest.approx(2)
    # direction does nothing, i does a lot: the raw contrast says upward loses, the model says no difference
    by_size = synthetic(lambda p, i, j: 40 + 5 * i, noise=(0.0,), K=8, seed=3)
    (res5,) = [r for r in claims(by_size) if r["claim"] == "upward beats downward"]
    assert res5["numbers"]["upward_minus_downward"]["noise 0"]["value"] < -15
    direction = res5["exploratory"]["model: upward minus downward at the mean distance |i - j| and equal i"]
    # (its interval covers 0 in 39 of 40 seeds of this matrix: not asserted, a 95 % interval misses 1 in 20)
    assert abs(direction["value"]) < 2 and direction["ci95"][1] - direction["ci95"][0] < 6
    assert transfer_model_weights(synthetic(exact, sizes=[1, 2]), 0) is None  # 2 cells cannot fit 5 terms
