"""Figures: every plot command writes a real image that depends on the run; curve data match by hand."""

from pathlib import Path

import helpers
import numpy as np
import pytest

from boxpush.analysis.curves import curve_stats, read_records, smooth


def test_curve_data_match_a_hand_computation(tmp_path):
    rows = [
        "replica,episode,step,length,distance,rotation,collision,goal,total,total_minus_rotation,score,success,wall"
    ]
    totals = {0: [1.0, 3.0, 5.0, 7.0], 1: [2.0, 2.0, 8.0, 0.0]}
    for rep, vals in totals.items():
        for e, v in enumerate(vals, 1):
            rows.append(f"{rep},{e},{e * 10},10,0,0.5,0,0,{v},{v - 0.5},0,0,0")
    (tmp_path / "episodes.csv").write_text("\n".join(rows[:1] + rows[5:] + rows[1:5]) + "\n")  # out of order on purpose
    rec = read_records(tmp_path)
    assert rec["total"].tolist() == [totals[0], totals[1]]
    # window 2: replica 0 → 1, 2, 4, 6; replica 1 → 2, 2, 5, 4
    assert smooth(rec["total"], 2).tolist() == [[1, 2, 4, 6], [2, 2, 5, 4]]
    mean, lo, hi = curve_stats(rec["total"], window=2)
    assert np.allclose(mean, [1.5, 2, 4.5, 5])
    se = np.array([np.std([1, 2], ddof=1), 0, np.std([4, 5], ddof=1), np.std([6, 4], ddof=1)]) / np.sqrt(2)
    assert np.allclose(hi - mean, se) and np.allclose(mean - lo, se)
    m, blo, bhi = curve_stats(rec["total"], window=1, ci="bootstrap")
    assert np.all(blo <= m + 1e-9) and np.all(bhi >= m - 1e-9)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    runs = []
    for seed, rot in ((0, "full"), (1, "no_rotation")):
        run = root / f"run{seed}"
        helpers.train(
            "env.n_agents=2",
            "train.n_seeds=2",
            "train.episodes=20",
            "algo.eps_steps=300",
            "train.eval_every_steps=0",
            "train.final_eval_episodes=2",
            "train.progress=false",
            f"seed={seed}",
            f"reward={rot}",
            f"hydra.run.dir={run}",
            timeout=300,
        )
        runs.append(run)
    return runs


def plot(*args):
    return helpers.run_script("plot.py", *args)


def test_every_figure_command_writes_images_that_differ_between_runs(two_runs):
    import imageio.v2 as imageio

    images = []
    for run in two_runs:
        proc = plot("all", run, "--window", "5")
        assert proc.returncode == 0, proc.stderr[-2000:]
        files = {p.name: p for p in (run / "figures").iterdir()}
        assert {"learning_curves.png", "trajectory.png", "episode.gif", "episode.mp4"} <= set(files)
        for f in files.values():
            assert f.stat().st_size > 5000
        images.append({k: imageio.imread(files[k]) for k in ("learning_curves.png", "trajectory.png")})
        gif = imageio.mimread(files["episode.gif"])
        assert len(gif) >= 2 and gif[0].shape == (400, 400, 3)
        with imageio.get_reader(files["episode.mp4"], format="FFMPEG") as reader:
            mp4 = [f for f in reader]
        # the GIF writer merges repeated frames (the held last one) into one longer frame: compare time
        from PIL import Image, ImageSequence

        gif_ms = sum(f.info["duration"] for f in ImageSequence.Iterator(Image.open(files["episode.gif"])))
        assert len(mp4) * 250 == gif_ms and mp4[0].shape == (400, 400, 3)  # 4 frames per second
    for key in ("learning_curves.png", "trajectory.png"):
        a, b = images[0][key], images[1][key]
        assert a.shape != b.shape or not np.array_equal(a, b), key


def test_curves_compare_reward_presets_and_write_pdf(two_runs, tmp_path):
    out = tmp_path / "ablation.pdf"
    proc = plot("curves", *two_runs, "--window", "5", "--pdf", "--out", out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert out.read_bytes()[:4] == b"%PDF"


def test_plot_refuses_a_folder_without_runs(tmp_path):
    proc = plot("curves", tmp_path)
    assert proc.returncode == 2 and "neither a run folder" in proc.stderr


def test_report_quotes_the_runs_and_the_transfer_matrix(two_runs, tmp_path):
    import json

    from boxpush.studies.report import main as report

    # a hand-made matrix: sizes 1..3, noise 0 and 0.1
    mean = [[[90, 80, 70], [60, 95, 85], [50, 40, 99]], [[80, 70, 60], [50, 90, 80], [45, 38, 98]]]
    se = [[[1.0] * 3] * 3] * 2
    proto = {
        "train_sizes": [1, 2, 3],
        "test_sizes": [1, 2, 3],
        "noise": [0.0, 0.1],
        "episodes": 100,
        "top_k": {"1": 1},
        "replicas_available": {"1": 2},
    }
    transfer = tmp_path / "transfer"
    transfer.mkdir()
    (transfer / "transfer.json").write_text(json.dumps({"protocol": proto, "mean": mean, "se": se}))
    out = tmp_path / "report"
    assert (
        report(
            [
                "--runs",
                *map(str, two_runs),
                "--transfer",
                str(transfer),
                "--out",
                str(out),
                "--ablation-size",
                "2",
                "--window",
                "5",
            ]
        )
        == 0
    )
    claims = json.loads((out / "claims.json").read_text())
    t = claims["transfer"]["noise_0"]
    assert t["upward"] == pytest.approx([(80 + 70 + 85) / 3, 3**0.5 / 3])
    assert t["downward"] == pytest.approx([(60 + 50 + 40) / 3, 3**0.5 / 3])
    assert t["diagonal_above_90"] == 2 and t["diagonal"]["2"] == [95, 1.0]
    assert claims["transfer"]["noise_drop_diagonal"] == {"1": 10, "2": 5, "3": 1}
    assert claims["transfer"]["noise_drop_vs_team_size_spearman"]["rho"] == pytest.approx(-1.0)
    abl = claims["ablation"]
    for run, preset in zip(two_runs, ("full", "no_rotation")):
        rec = read_records(run)
        last = smooth(rec["total"], 5)[:, -1]
        assert abl[preset]["total"]["final"][0] == pytest.approx(last.mean())
        result = json.loads((run / "result.json").read_text())
        # (the mean of the replicas' scores as result.json stores them: rounded to 4 decimals)
        assert abl[preset]["final_greedy"][0] == pytest.approx(result["final_score_mean"], abs=1e-3)
    rows = (out / "fig4_curves.csv").read_text().splitlines()
    assert len(rows) == 1 + abl["episodes"] and "full_total_mean" in rows[0]
    assert len((out / "training_summary.csv").read_text().splitlines()) == 3
    assert report(["--runs", str(two_runs[0]), "--out", str(out)]) == 2  # no n = 8 pair: one clear line


def test_training_table_holds_each_replicas_final_score_and_keeps_rows_of_runs_not_given(two_runs, tmp_path, capsys):
    import csv
    import json

    from boxpush.analysis.training_table import main as table

    out = tmp_path / "training.csv"
    assert table([*map(str, two_runs), "--out", str(out), "--window", "5"]) == 0
    rows = list(csv.DictReader(open(out)))
    assert [(r["n_agents"], float(r["rotation"])) for r in rows] == [("2", 0.1), ("2", 0.0)]
    for run, row in zip(two_runs, rows):
        scores = json.loads((run / "result.json").read_text())["final_scores"]
        assert json.loads(row["final_scores"]) == pytest.approx(scores, abs=1e-4)
        assert float(row["final_score_mean"]) == pytest.approx(np.mean(scores))
        assert float(row["best_half_mean"]) == pytest.approx(max(scores))  # 2 replicas: the better one
        assert float(row["final_score_min"]) == pytest.approx(min(scores))
        low, high = float(row["final_score_ci95_low"]), float(row["final_score_ci95_high"])
        assert min(scores) - 1e-9 <= low <= np.mean(scores) <= high <= max(scores) + 1e-9
    # a later call with one run rewrites its row and keeps the other's
    first = out.read_text()
    assert table([str(two_runs[0]), "--out", str(out), "--window", "5"]) == 0
    assert out.read_text() == first and "kept from" in capsys.readouterr().out
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    assert table([str(two_runs[0]), "--out", str(tmp_path / "other.csv")]) == 2
    assert "not a training table" in capsys.readouterr().err
    assert table([str(tmp_path), "--out", str(out)]) == 2


def video_frames(n=7, h=48, w=64):
    """Frames a codec keeps apart: a flat colour per frame and a white square that moves right."""
    frames = []
    for t in range(n):
        f = np.zeros((h, w, 3), dtype=np.uint8)
        f[...] = (30 * t, 200 - 20 * t, 120)
        f[8:24, 4 + 6 * t : 20 + 6 * t] = 255
        frames.append(f)
    return frames


def test_video_writes_a_gif_and_an_mp4_that_read_back(tmp_path):
    import imageio.v2 as imageio

    from boxpush.analysis.episode import save_video

    frames = video_frames()
    written = save_video(frames, tmp_path / "episode.gif", fps=4)
    assert written == [tmp_path / "episode.gif", tmp_path / "episode.mp4"]
    with imageio.get_reader(written[1], format="FFMPEG") as reader:
        back = [f for f in reader]
        assert reader.get_meta_data()["fps"] == 4
    assert len(back) == len(frames) and back[0].shape == (48, 64, 3)
    # lossy, but each frame is still its own: closest to the frame it was made from
    err = np.array([[np.abs(b.astype(int) - f.astype(int)).mean() for f in frames] for b in back])
    assert (err.argmin(1) == np.arange(len(frames))).all() and err.diagonal().max() < 8, err.diagonal()
    assert len(imageio.mimread(written[0])) == len(frames)


def test_video_failure_is_one_clear_line_and_leaves_no_partial_mp4(tmp_path, monkeypatch):
    from boxpush.analysis.episode import VideoError, save_video

    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(tmp_path / "no-ffmpeg"))  # imageio-ffmpeg takes it unchecked
    with pytest.raises(VideoError, match=r"cannot write .*episode\.mp4: ") as info:
        save_video(video_frames(), tmp_path / "episode.gif", fps=4)
    assert "\n" not in str(info.value)
    assert (tmp_path / "episode.gif").exists() and not (tmp_path / "episode.mp4").exists()


def test_baselines_table_and_replica_rows_recompute_from_the_records(two_runs, tmp_path, capsys):
    """``python -m boxpush.studies.baselines``: each replica's row holds its final score and the means of its
    last ``--window`` episodes as episodes.csv has them (the box's angular speed included), and the run's
    row is the mean over its replicas."""
    import csv
    import json

    from boxpush.studies import baselines

    out = tmp_path / "baselines"
    assert baselines.main([*map(str, two_runs), "--out", str(out), "--window", "5"]) == 0
    replicas = list(csv.DictReader((out / "replicas.csv").open()))
    runs = json.loads((out / "baselines.json").read_text())["runs"]
    assert len(replicas) == 4 and len(runs) == 2
    for run in two_runs:
        records = list(csv.DictReader((run / "episodes.csv").open()))
        summary = next(r for r in runs if Path(r["run"]).name == run.name)
        speeds, rotations = [], []
        for replica in (0, 1):
            last = [r for r in records if int(r["replica"]) == replica][-5:]
            row = next(r for r in replicas if r["run"] == run.name and int(r["replica"]) == replica)
            speeds.append(sum(float(r["angular_speed"]) for r in last) / 5)
            rotations.append(sum(float(r["rotation"]) for r in last) / 5)
            assert float(row["rotation_last_mean"]) == pytest.approx(rotations[-1], abs=1e-4)
            assert float(row["angular_speed_last_mean"]) == pytest.approx(speeds[-1], abs=1e-4)
            assert float(row["length_last_mean"]) == pytest.approx(sum(int(r["length"]) for r in last) / 5)
            assert float(row["final_score"]) == pytest.approx(summary["final_scores"][replica], abs=0.01)
        assert summary["angular_speed_last_mean"] == pytest.approx(sum(speeds) / 2, rel=1e-5)
        assert summary["rotation_last_mean"] == pytest.approx(sum(rotations) / 2, rel=1e-5, abs=1e-9)
        assert 0 < summary["angular_speed_last_mean"] < 5  # rad/s: random pushes turn the box, slowly
    # the runs archived (what a study commits) give the same table
    from boxpush.analysis.archive import main as archive

    assert archive([*map(str, two_runs), "--out", str(tmp_path / "archive")]) == 0
    assert baselines.main([str(tmp_path / "archive"), "--out", str(tmp_path / "from_archive"), "--window", "5"]) == 0
    again = json.loads((tmp_path / "from_archive" / "baselines.json").read_text())["runs"]
    drop = lambda rows: [{k: v for k, v in r.items() if k != "run"} for r in rows]
    assert drop(again) == drop(runs)
    assert (tmp_path / "from_archive" / "replicas.csv").read_text() == (out / "replicas.csv").read_text()
    assert not any(r["resumed"] for r in runs)
    # a run resumed from a checkpoint: its wall time is its last session's, and the table says so
    import shutil

    part = shutil.copytree(two_runs[0], tmp_path / "resumed" / two_runs[0].name)
    result = json.loads((part / "result.json").read_text())
    (part / "result.json").write_text(json.dumps({**result, "env_steps_this_session": result["env_steps"] - 1}))
    assert baselines.main([str(part), "--out", str(tmp_path / "from_resumed"), "--window", "5"]) == 0
    assert json.loads((tmp_path / "from_resumed" / "baselines.json").read_text())["runs"][0]["resumed"]
    assert "min (resumed)" in capsys.readouterr().out


def test_baselines_decide_fails_on_the_bonferroni_interval_over_the_comparisons_made():
    """Four joint-vs-IQL comparisons (two methods at two team sizes): each is decided at 1 − 0.05/4, an
    interval that contains the 95 % one; far below IQL is "fails holds", level with it "does not hold",
    and a difference whose interval straddles −10 is "not established"."""
    import numpy as np

    from boxpush.studies import baselines
    from boxpush.studies.fig5_claims import FAILS, HOLDS, OPEN

    rng = np.random.default_rng(0)
    iql = 80 + rng.normal(0, 5, 10)
    joint = {  # (n, method): scores
        (4, "vdn"): 5 + rng.normal(0, 3, 10),  # about −75
        (4, "qmix"): iql + rng.normal(0, 0.5, 10),  # about 0
        (8, "vdn"): 70 + rng.normal(0, 12, 10),  # about −10, noisy
        (8, "qmix"): 4 + rng.normal(0, 3, 10),
    }
    rows = [{"n_agents": n, "algo": "iql", "final_scores": iql.tolist()} for n in (4, 8)]
    rows += [{"n_agents": n, "algo": a, "final_scores": s.tolist()} for (n, a), s in joint.items()]
    versus = {(v["n_agents"], v["method"]): v for v in baselines.against_iql(rows)}
    assert set(versus) == set(joint)
    for v in versus.values():
        assert v["family_confidence"] == pytest.approx(1 - 0.05 / 4)
        (lo, hi), (flo, fhi) = v["ci95"], v["ci_family"]
        assert flo < lo < v["difference"] < hi < fhi
    assert [versus[k]["fails"] for k in joint] == [HOLDS, FAILS, OPEN, HOLDS]
    assert baselines.fails_outcome((-10.5, -10.1)) == HOLDS and baselines.fails_outcome((-9.9, 5)) == FAILS
    assert baselines.fails_outcome((-10.1, -9.9)) == OPEN
