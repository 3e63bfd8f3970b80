"""The sensitivity comparison: one size's headline numbers in a variant world against the baseline's."""

import csv
import json
import math

import helpers
import numpy as np
import pytest
from scipy import stats

from boxpush.analysis.inference import difference
from boxpush.analysis.training_table import FIELDS
from boxpush.studies.sensitivity import main

TEST_SIZES = list(range(1, 11))


def folder(path, rows, shift=0.0, seed=0, K=5, episodes=20, scores=None, spread=3.0, **protocol):
    """A fig5-report-like folder: transfer/transfer.json with the given training sizes, each kept replica k
    scoring 50 + 3·j/10 + its own offset (SD ``spread``; + ``shift``) in every cell, and optionally a
    training.csv."""
    rng = np.random.default_rng(seed)
    P, I, J = 2, len(rows), len(TEST_SIZES)
    base = 50 + 3 * np.array(TEST_SIZES) / 10
    replica_mean = (
        base[None, None, :, None]
        + shift
        + rng.normal(0, spread, size=(1, I, 1, K))
        + rng.normal(0, spread / 3, size=(P, I, J, K))
    )
    replica_mean[1] -= 2.0  # 10 % random actions cost 2 points in every cell
    data = {
        "protocol": helpers.transfer_protocol(rows, TEST_SIZES, [0.0, 0.1], K, episodes, protocol),
        "mean": replica_mean.mean(-1).tolist(),
        "replica_mean": replica_mean.tolist(),
        "replica_episodes": np.full((I, J, K), episodes).tolist(),
    }
    (path / "transfer").mkdir(parents=True)
    (path / "transfer" / "transfer.json").write_text(json.dumps(data))
    if scores is not None:
        with open(path / "training.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS)
            w.writeheader()
            for i in rows:
                w.writerow(
                    {**{k: 0 for k in FIELDS}, "n_agents": i, "rotation": 0.1, "final_scores": json.dumps(scores)}
                )
    return path, replica_mean


def test_each_statistic_and_its_difference_to_the_baseline(tmp_path):
    base, bm = folder(tmp_path / "base", [7, 8], scores=[80.0, 85, 90, 95, 70, 88, 91, 60, 99, 75])
    var, vm = folder(tmp_path / "var", [8], shift=-6.0, seed=1, scores=[70.0, 65, 80, 90, 60, 72, 81, 50, 85, 66])
    out = tmp_path / "s.json"
    assert main([str(base), f"wall={var}", "--out", str(out)]) == 0
    res = json.loads(out.read_text())["variants"]["wall"]["numbers"]
    b8, v8 = bm[:, 1], vm[:, 0]  # [P, J, K] of the row i = 8
    diag = res["N_i^i"]
    assert diag["baseline"]["value"] == pytest.approx(b8[0, 7].mean())
    assert diag["variant_minus_baseline"]["value"] == pytest.approx(v8[0, 7].mean() - b8[0, 7].mean())
    # equal clusters: the difference's interval is Welch's over the replicas' cell means
    a, b = v8[0, 7], b8[0, 7]
    va, vb = a.var(ddof=1) / 5, b.var(ddof=1) / 5
    half = stats.t.ppf(0.975, (va + vb) ** 2 / (va**2 / 4 + vb**2 / 4)) * math.sqrt(va + vb)
    lo, hi = diag["variant_minus_baseline"]["ci95"]
    assert hi - lo == pytest.approx(2 * half, rel=0.1)
    assert res["upward mean (j > i)"]["variant"]["value"] == pytest.approx(v8[0, 8:].mean())
    assert res["downward mean (j < i)"]["baseline"]["value"] == pytest.approx(b8[0, :7].mean())
    change = res["row change, 10 % random actions"]
    assert change["baseline"]["value"] == pytest.approx(-2.0, abs=0.5) and change["variant"]["value"] == pytest.approx(
        -2.0, abs=0.5
    )
    assert change["variant_minus_baseline"]["ci95"][0] < 0 < change["variant_minus_baseline"]["ci95"][1]
    # the shift of -6 is found in every level statistic
    for s in ("N_i^i", "upward mean (j > i)", "downward mean (j < i)"):
        lo, hi = res[s]["variant_minus_baseline"]["ci95"]
        assert lo < -6 < hi < 0, (s, lo, hi)
    greedy = res["final greedy score, all replicas"]["variant_minus_baseline"]
    ref = difference([70.0, 65, 80, 90, 60, 72, 81, 50, 85, 66], [80.0, 85, 90, 95, 70, 88, 91, 60, 99, 75])
    assert greedy["difference"] == pytest.approx(ref["difference"]) and greedy["welch_p"] == pytest.approx(
        ref["welch_p"]
    )


def test_a_baseline_without_replica_scores_or_another_protocol(tmp_path, capsys):
    base, _ = folder(tmp_path / "base", [8])  # no training.csv
    var, _ = folder(tmp_path / "var", [8], seed=1, scores=[1.0, 2.0, 3.0])
    assert main([str(base), f"v={var}"]) == 0
    assert "n/a (baseline's replicas not recorded)" in capsys.readouterr().out
    other, _ = folder(tmp_path / "other", [8], episodes=21)
    assert main([str(base), f"v={other}"]) == 2 and "episodes = 105, the baseline's 100" in capsys.readouterr().err
    fewer, _ = folder(tmp_path / "fewer", [8], K=4, episodes=25)
    assert main([str(base), f"v={fewer}"]) == 2 and "top_k of size 8 = 4, the baseline's 5" in capsys.readouterr().err
    seven, _ = folder(tmp_path / "seven", [7])
    assert main([str(base), f"v={seven}"]) == 2 and "no row of training size 8" in capsys.readouterr().err
    assert main([str(base), str(var)]) == 2 and "NAME=FOLDER" in capsys.readouterr().err


def test_moves_nothing_holds_fails_or_is_not_established_by_the_margin(tmp_path):
    """The stated test: every difference's 99 % interval inside ±5 (holds), one wholly outside (does not
    hold), else not established; without the baseline's replica scores it cannot hold."""
    steady = [90.0, 91, 89, 90, 92, 88, 90, 91, 89, 90]
    base, _ = folder(tmp_path / "base", [8], spread=0.5, K=10, scores=steady)
    same, _ = folder(tmp_path / "same", [8], spread=0.5, K=10, seed=1, scores=steady[::-1])
    far, _ = folder(tmp_path / "far", [8], shift=-20.0, spread=0.5, K=10, seed=2, scores=[s - 20 for s in steady])
    out = tmp_path / "s.json"
    assert main([str(base), f"same={same}", f"far={far}", "--out", str(out)]) == 0
    res = json.loads(out.read_text())["variants"]
    same_test, far_test = res["same"]["moves_nothing"], res["far"]["moves_nothing"]
    assert same_test["outcome"] == "holds" and same_test["family_confidence"] == pytest.approx(0.99)
    for s, v in res["same"]["numbers"].items():
        lo, hi = v["variant_minus_baseline"]["ci_family"]
        assert -5 < lo < hi < 5, s
        if "ci95" in v["variant_minus_baseline"]:  # the 99 % interval is the wider
            lo95, hi95 = v["variant_minus_baseline"]["ci95"]
            assert lo <= lo95 and hi95 <= hi, s
    assert far_test["outcome"] == "does not hold"
    assert {"N_i^i", "upward mean (j > i)", "final greedy score, all replicas"} <= set(far_test["moved_beyond_margin"])
    assert "row change, 10 % random actions" not in far_test["moved_beyond_margin"]  # -20 in both noise levels
    # the same world without the baseline's replica scores: four intervals inside, the fifth missing
    bare, _ = folder(tmp_path / "bare", [8], spread=0.5, K=10)
    assert main([str(bare), f"same={same}", "--out", str(out)]) == 0
    test = json.loads(out.read_text())["variants"]["same"]["moves_nothing"]
    assert test["outcome"] == "not established" and test["not_tested"] == ["final greedy score, all replicas"]
