"""Fig. 5's diagonal in a variant world against the study's: claim 1 on it, and the per-size differences."""

import json
import math

import helpers
import numpy as np
import pytest

from boxpush.studies.variant_diagonal import main

SIZES = list(range(1, 11))
K, EPISODES = 5, 20


def protocol(train_sizes, test_sizes, noise, **changes):
    world = {"max_steps": 150, "obs_scalars": ["alpha", "beta", "omega", "v"]}
    return helpers.transfer_protocol(
        train_sizes, test_sizes, noise, K, EPISODES, {"test_task": {"name": "t"}, "world": world, **changes}
    )


def write(path, replica_mean, proto):
    """A transfer.json of ``replica_mean [P, I, J, K]`` (every kept replica playing EPISODES in every cell)."""
    P, I, J, _ = replica_mean.shape
    data = {
        "protocol": proto,
        "mean": replica_mean.mean(-1).tolist(),
        "replica_mean": replica_mean.tolist(),
        "replica_episodes": np.full((I, J, K), EPISODES).tolist(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def baseline(tmp_path, level=94.0, seed=0):
    """A fig5-report folder: a 10 x 10 matrix at noise 0 and 0.1, every cell about ``level``."""
    rng = np.random.default_rng(seed)
    m = level + rng.normal(0, 2.0, size=(2, 10, 10, K))
    write(tmp_path / "base" / "transfer" / "transfer.json", m, protocol(SIZES, SIZES, [0.0, 0.1]))
    return tmp_path / "base", m


def variant(tmp_path, levels: dict[int, float], rng_seed=1, spread=1.0, noise=(0.0,), **changes):
    """A variant folder: diagonal/n<i>/transfer.json, N_i^i's kept replicas about ``levels[i]``."""
    rng = np.random.default_rng(rng_seed)
    cells = {}
    for i, level in levels.items():
        cells[i] = level + rng.normal(0, spread, size=(1, 1, 1, K))
        proto = protocol([i], [i], list(noise), **changes)
        write(tmp_path / "var" / "diagonal" / f"n{i}" / "transfer.json", cells[i], proto)
    return tmp_path / "var", cells


def run(tmp_path, base, var, capsys):
    out = tmp_path / "out.json"
    assert main([str(base), str(var), "--out", str(out)]) == 0
    return json.loads(out.read_text()), capsys.readouterr().out


def test_a_high_diagonal_holds_and_each_difference_is_the_two_studies_cell_means(tmp_path, capsys):
    base, m = baseline(tmp_path)
    no_v = {"max_steps": 150, "obs_scalars": ["alpha", "beta", "omega"]}  # the layout is what a variant changes
    var, cells = variant(tmp_path, {i: 96.0 for i in SIZES}, world=no_v)
    result, printed = run(tmp_path, base, var, capsys)
    assert result["claim_1"]["verdict"] == "holds"
    assert result["claim_1"]["numbers"]["lower_bound_above_90"] == SIZES
    for i in SIZES:
        d = result["variant_minus_baseline"]["per_size"][str(i)]
        ours, theirs = cells[i][0, 0, 0], m[0, i - 1, i - 1]
        assert d["value"] == pytest.approx(ours.mean() - theirs.mean(), abs=1e-9)
        # equal episodes per replica: the cluster bootstrap's SE is about Welch's over replica means
        u, w = ours.var(ddof=1) / K, theirs.var(ddof=1) / K
        assert d["se"] == pytest.approx(math.sqrt(u + w), rel=0.15)
        welch_df = (u + w) ** 2 / (u**2 / (K - 1) + w**2 / (K - 1))
        assert d["df"] == pytest.approx(welch_df, rel=0.3)
        lo, hi = d["ci95"]
        flo, fhi = d["ci_family"]
        assert flo < lo < d["value"] < hi < fhi
    mean = result["variant_minus_baseline"]["diagonal_mean"]
    expected = np.mean([cells[i].mean() - m[0, i - 1, i - 1].mean() for i in SIZES])
    assert mean["value"] == pytest.approx(expected, abs=1e-9)
    assert mean["se"] < min(result["variant_minus_baseline"]["per_size"][str(i)]["se"] for i in SIZES)
    assert "**holds**" in printed and "| mean |" in printed


def test_one_size_wholly_below_90_fails_claim_1_and_missing_sizes_make_it_incomplete(tmp_path, capsys):
    base, _ = baseline(tmp_path)
    var, _ = variant(tmp_path, {**{i: 96.0 for i in SIZES}, 3: 70.0})
    result, _ = run(tmp_path, base, var, capsys)
    assert result["claim_1"]["verdict"] == "does not hold"
    assert 3 not in result["claim_1"]["numbers"]["lower_bound_above_90"]
    assert result["variant_minus_baseline"]["per_size"]["3"]["ci_family"][1] < -10

    var2, _ = variant(tmp_path / "part", {8: 96.0, 9: 96.0})
    result, _ = run(tmp_path, base, var2, capsys)
    assert result["claim_1"]["verdict"] == "incomplete (holds on trained sizes 8, 9)"
    assert result["sizes"] == [8, 9]


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"episodes": 2 * K * EPISODES}, "episodes = 200, the baseline's 100"),
        ({"top_k": {"4": K - 1}}, "top_k of size 4 = 4, the baseline's 5"),
        ({"noise": [0.1]}, "no noise-0 level"),
        ({"seed": 1}, "seed = 1, the baseline's 0"),
        ({"world": {"max_steps": 100, "obs_scalars": ["alpha"]}}, "world (but obs_scalars)"),
        ({"replicas_available": {}}, "replicas_available of size 4 = None, the baseline's 10"),
    ],
)
def test_a_diagonal_measured_otherwise_is_refused_in_one_line(tmp_path, capsys, changes, message):
    base, _ = baseline(tmp_path)
    var, _ = variant(tmp_path, {4: 96.0}, **changes)
    assert main([str(base), str(var)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (var / "diagonal.json").exists()


def test_a_variant_folder_without_a_diagonal_is_refused(tmp_path, capsys):
    base, _ = baseline(tmp_path)
    (tmp_path / "empty").mkdir()
    assert main([str(base), str(tmp_path / "empty")]) == 2
    assert "holds no n<i>/transfer.json" in capsys.readouterr().err
