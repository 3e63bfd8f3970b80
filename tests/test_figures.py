"""Figures: every plot command writes a real image that depends on the run; curve data match by hand."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from boxpush.analysis.curves import curve_stats, read_records, smooth

ROOT = Path(__file__).resolve().parents[1]


def test_curve_data_match_a_hand_computation(tmp_path):
    rows = ["replica,episode,step,length,distance,rotation,collision,goal,total,total_minus_rotation,score,success,wall"]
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
        proc = subprocess.run([sys.executable, "train.py", "env.n_agents=2", "train.n_seeds=2", "train.episodes=20",
                               "algo.eps_steps=300", "train.eval_every_steps=0", "train.final_eval_episodes=2",
                               "train.progress=false", f"seed={seed}", f"reward={rot}", f"hydra.run.dir={run}"],
                              cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        runs.append(run)
    return runs


def plot(*args):
    return subprocess.run([sys.executable, "plot.py", *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_every_figure_command_writes_images_that_differ_between_runs(two_runs):
    import imageio.v2 as imageio

    images = []
    for run in two_runs:
        proc = plot("all", run, "--window", "5")
        assert proc.returncode == 0, proc.stderr[-2000:]
        files = {p.name: p for p in (run / "figures").iterdir()}
        assert {"learning_curves.png", "trajectory.png", "episode.gif"} <= set(files)
        for f in files.values():
            assert f.stat().st_size > 5000
        images.append({k: imageio.imread(files[k]) for k in ("learning_curves.png", "trajectory.png")})
        gif = imageio.mimread(files["episode.gif"])
        assert len(gif) >= 2 and gif[0].shape == (400, 400, 3)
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
