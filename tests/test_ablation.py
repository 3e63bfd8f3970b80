"""Fig. 4's ablation at the paper's length: replicas pooled over runs of one preset, the stated tests' outcomes,
a mid-training dip seen by the stability test, and every replica's binned curve."""

import csv
import json

import numpy as np
import pytest

from boxpush.analysis.curves import smooth
from boxpush.studies.ablation import FAMILY_CONFIDENCE, drawdown, main
from boxpush.training.logging import COLUMNS
from boxpush.training.run_folder import RUN_FORMAT

E, WINDOW = 200, 10


def fake_run(path, rotation, seed, total, rot, greedy):
    """A finished run folder as train.py leaves it, with the given per-replica curves ``[R, E]`` of R_tot and
    R_rot (R_tot − R_rot follows) and final greedy scores."""
    path.mkdir(parents=True)
    R = len(total)
    with open(path / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for k in range(R):
            for e in range(E):
                row = {c: 0 for c in COLUMNS}
                row.update(
                    replica=k,
                    episode=e + 1,
                    step=20 * (e + 1),
                    length=20,
                    rotation=rot[k, e],
                    total=total[k, e],
                    total_minus_rotation=total[k, e] - rot[k, e],
                    agent_return_min=total[k, e],
                    agent_return_max=total[k, e],
                    score=total[k, e],
                )
                w.writerow(row)
    config = {"env": {"n_agents": 8}, "reward": {"rotation": rotation}, "algo": {"name": "iql"}}
    (path / "run.json").write_text(json.dumps({"format": RUN_FORMAT, "config": config}))
    result = {
        "seed": seed,
        "episodes": E,
        "env_steps": 20 * E,
        "replica_steps_this_session": 20 * E * R,
        "final_scores": list(greedy),
        "final_score_mean": float(np.mean(greedy)),
        "final_score_se": float(np.std(greedy, ddof=1) / np.sqrt(R)),
        "final_success_mean": 1.0,
        "wall_seconds_this_session": 10.0,
    }
    (path / "result.json").write_text(json.dumps(result))
    return path


def curves(level, R, seed, dip=0.0):
    """R learning curves rising to ``level`` by mid-training, with a dip of ``dip`` points at 70-80 % of it."""
    rng = np.random.default_rng(seed)
    e = np.arange(E)
    base = level * np.minimum(1, e / (E / 2))
    base = base - dip * ((e >= 0.7 * E) & (e < 0.8 * E))
    total = base[None] + rng.normal(0, 1.0, (R, E))
    rot = np.where(e < E / 4, -0.3 * np.sin(np.pi * e / (E / 4)), 0.0)[None] + rng.normal(0, 0.005, (R, E))
    return total, rot


def study(tmp_path, full_level=99.0, no_rot_level=99.0, dip=0.0, seeds=((0, 1), (0, 1))):
    runs = []
    for preset, rotation, level, preset_seeds in (
        ("full", 0.1, full_level, seeds[0]),
        ("no_rotation", 0.0, no_rot_level, seeds[1]),
    ):
        for part, s in enumerate(preset_seeds):
            total, rot = curves(level, 4, seed=10 * s + (rotation > 0), dip=dip if rotation > 0 else 0.0)
            greedy = level - np.abs(np.random.default_rng(s).normal(0, 2, 4))
            runs.append(
                fake_run(tmp_path / f"{preset}_part{part}", rotation, s, total, rot if rotation else 0 * rot, greedy)
            )
    return runs


def run_main(tmp_path, runs):
    out = tmp_path / "out"
    rc = main([*map(str, runs), "--out", str(out), "--window", str(WINDOW), "--bin-episodes", "50"])
    return rc, out


def test_replicas_of_runs_with_their_own_seeds_are_pooled_and_every_curve_is_kept(tmp_path):
    runs = study(tmp_path)
    rc, out = run_main(tmp_path, runs)
    assert rc == 0
    res = json.loads((out / "fig4_inference.json").read_text())
    assert res["replicas"] == {"full": 8, "no_rotation": 8} and res["family_confidence"] == pytest.approx(1 - 0.05 / 3)
    pooled = []
    for run in runs[:2]:
        rows = list(csv.DictReader(open(run / "episodes.csv")))
        pooled += [[float(r["total"]) for r in rows if int(r["replica"]) == k] for k in range(4)]
    final = smooth(np.array(pooled), WINDOW)[:, -1]
    assert res["(a) R_tot with R_rot"]["mean"] == pytest.approx(final.mean(), abs=1e-3)
    lo95, hi95 = res["(a) R_tot with R_rot"]["ci95"]
    lo, hi = res["(a) R_tot with R_rot"]["ci_family"]
    assert lo <= lo95 < hi95 <= hi  # the family's interval is the wider
    binned = list(csv.DictReader(open(out / "fig4_replica_curves.csv")))
    assert len(binned) == 2 * 8 * (E // 50)
    first = [r for r in binned if r["preset"] == "full" and r["seed"] == "0" and r["replica"] == "0"][0]
    assert float(first["total"]) == pytest.approx(np.mean(pooled[0][:50]), abs=1e-3)
    # the levels, a steady curve and no difference: (a) and (b) hold, the ablation has no effect (within ±5)
    assert res["outcomes"] == {
        "(a) converges to almost 100 and stays stable": "holds",
        "(b) R_rot first falls, then rises to about 0": "holds",
        "(c)/(d) without R_rot the reward reaches only about 80 % of the full capacity": "does not hold",
    }


def test_a_mid_training_dip_fails_stability_that_each_replicas_end_does_not_see(tmp_path):
    rc, out = run_main(tmp_path, study(tmp_path, dip=30.0))
    assert rc == 0
    res = json.loads((out / "fig4_inference.json").read_text())
    fall = res["(a) stability: the mean curve's largest fall below its running best over the last half"]
    assert fall["value"] == pytest.approx(30, abs=3) and fall["ci_family"][0] > 10
    # the 8-replica study's measure, each replica's end against its best of the last third, misses it
    assert res["each replica's drop below its own best of the last third"]["mean"] < 5
    assert res["outcomes"]["(a) converges to almost 100 and stays stable"] == "does not hold"


def test_the_ablation_holds_for_a_20_point_effect(tmp_path):
    rc, out = run_main(tmp_path, study(tmp_path, full_level=99.0, no_rot_level=79.0))
    assert rc == 0
    res = json.loads((out / "fig4_inference.json").read_text())
    d = res["(c) - (d): training return without the rotation term"]
    assert d["difference"] == pytest.approx(20, abs=1.5) and d["ci_family"][0] > 0
    assert res["outcomes"]["(c)/(d) without R_rot the reward reaches only about 80 % of the full capacity"] == "holds"
    assert FAMILY_CONFIDENCE == pytest.approx(0.98333, abs=1e-4)


def test_two_runs_of_one_preset_with_one_seed_are_refused(tmp_path, capsys):
    rc, _ = run_main(tmp_path, study(tmp_path, seeds=((0, 0), (0,))))
    assert rc == 2
    assert "runs pooled into one preset need distinct recorded seeds" in capsys.readouterr().err


def test_drawdown():
    assert drawdown(np.array([1.0, 2, 3])) == 0
    assert drawdown(np.array([5.0, 2, 4, 1, 6])) == 4


def test_pooled_parts_must_be_alike_but_for_the_seed(tmp_path, capsys):
    runs = study(tmp_path)
    result = json.loads((runs[1] / "result.json").read_text())
    (runs[1] / "result.json").write_text(json.dumps({**result, "episodes": E + 1}))
    rc, _ = run_main(tmp_path, runs)
    assert rc == 2 and "differ in episodes" in capsys.readouterr().err


def test_a_real_effect_under_the_margin_is_not_the_papers(tmp_path):
    """A 2-point difference whose interval lies inside (0, 5): R_rot helps, but by far less than the paper's
    20 points, so the claim does not hold (the stated precedence)."""
    rc, out = run_main(tmp_path, study(tmp_path, full_level=99.0, no_rot_level=97.0))
    assert rc == 0
    res = json.loads((out / "fig4_inference.json").read_text())
    lo, hi = res["(c) - (d): training return without the rotation term"]["ci_family"]
    assert 0 < lo < hi < 5
    assert (
        res["outcomes"]["(c)/(d) without R_rot the reward reaches only about 80 % of the full capacity"]
        == "does not hold"
    )


def test_parts_archived_on_another_machine_report_as_the_runs_themselves(tmp_path, capsys):
    """A study trained in parts on machines whose outputs/ is lost: each part archived (run.json, result.json,
    the reports' columns of episodes.csv, compressed) gives the same report, alone or pooled with a live part."""
    from boxpush.analysis.archive import main as archive
    from boxpush.analysis.curves import read_records
    from boxpush.training.logging import ARCHIVED_COLUMNS

    runs = study(tmp_path)
    _, live = run_main(tmp_path, runs)
    seed0 = [r for r in runs if r.name.endswith("part0")]
    assert archive([*map(str, seed0), "--out", str(tmp_path / "archive")]) == 0
    assert capsys.readouterr().out.count("MB of episode records") == 2
    archived = sorted((tmp_path / "archive").iterdir())
    assert [p.name for p in archived] == [r.name for r in seed0]
    assert sorted(p.name for p in archived[0].iterdir()) == ["episodes.csv.xz", "result.json", "run.json"]
    assert (archived[0] / "episodes.csv.xz").stat().st_size < (seed0[0] / "episodes.csv").stat().st_size / 3
    rec, kept = read_records(archived[0]), read_records(seed0[0])
    for c in kept:
        if c in ARCHIVED_COLUMNS:
            assert np.array_equal(rec[c], kept[c]), c
        else:
            assert np.isnan(rec[c]).all(), c  # left out of the archive: unknown, not zero
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for p in archived + [r for r in runs if r not in seed0]:
        (mixed / p.name).symlink_to(p.resolve())
    rc = main([str(mixed), "--out", str(tmp_path / "pooled"), "--window", str(WINDOW), "--bin-episodes", "50"])
    assert rc == 0
    for name in ("fig4_inference.json", "fig4_curves.csv", "fig4_replica_curves.csv"):
        assert (tmp_path / "pooled" / name).read_bytes() == (live / name).read_bytes(), name


def test_an_unfinished_run_is_not_archived_and_nothing_is_written(tmp_path, capsys):
    from boxpush.analysis.archive import main as archive

    runs = study(tmp_path)
    (runs[1] / "result.json").unlink()
    assert archive([*map(str, runs), "--out", str(tmp_path / "archive")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("archive: ") and "has not finished (no result.json)" in err and err.count("\n") == 1
    assert not (tmp_path / "archive").exists()


def test_an_archive_never_replaces_a_folder_that_is_not_one_and_a_damaged_archive_is_one_line(tmp_path, capsys):
    from boxpush.analysis.archive import main as archive

    runs = study(tmp_path)
    out = tmp_path / "archive"
    (out / runs[0].name).mkdir(parents=True)
    (out / runs[0].name / "checkpoint.pt").write_bytes(b"a live run's")
    assert archive([str(runs[0]), "--out", str(out)]) == 2
    assert "exists and is not an archive" in capsys.readouterr().err
    assert (out / runs[0].name / "checkpoint.pt").exists()
    assert archive([str(runs[1]), "--out", str(out)]) == 0
    assert archive([str(runs[1]), "--out", str(out)]) == 0  # archived again: the earlier archive is replaced
    assert archive([str(out / runs[1].name), "--out", str(tmp_path / "again")]) == 2
    assert "is already an archive" in capsys.readouterr().err
    xz = out / runs[1].name / "episodes.csv.xz"
    xz.write_bytes(xz.read_bytes()[:200])  # cut short, as by a full disk
    rc = main([str(out / runs[1].name), str(runs[2]), "--out", str(tmp_path / "report")])
    err = capsys.readouterr().err
    assert (
        rc == 2 and err.startswith("ablation: ") and "is not readable episode records" in err and err.count("\n") == 1
    )
