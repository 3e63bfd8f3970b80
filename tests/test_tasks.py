"""The task layer (conf/task/, boxpush/env/task.py): every task's geometry, the T as before, bad input."""

import math
from dataclasses import asdict
from pathlib import Path

import helpers
import numpy as np
import pytest
import torch
from tensordict import TensorDict

from boxpush.env import BoxPushEnv, ConfigError, EnvConfig, TaskConfig, geometry, task_preset
from boxpush.env.sensing import OBSTACLE
from boxpush.env.task import FACES, check_in_arena, task_names
from boxpush.training.checkpoint import split_task

TASKS = task_names()
DATA = Path(__file__).parent / "data"


def test_the_presets_are_the_yaml_files_and_each_names_itself():
    assert {"t", "l", "line", "t_obstacles"} <= set(TASKS)
    for name in TASKS:
        assert task_preset(name).name == name  # records and folder names use the name; the file is the preset


def alpha_beta(task: TaskConfig, pos, angle):
    pos, angle = np.asarray(pos, dtype=np.float64)[None], np.array([angle])
    target = np.array(task.target.position)
    return geometry.alpha(pos, angle, target), geometry.beta(pos, target, math.radians(task.target.angle_deg))


@pytest.mark.parametrize("name", TASKS)
def test_the_goal_pose_and_its_point_reflection_score_1_and_a_turn_by_delta_scores_its_cosine(name):
    task = task_preset(name)
    (x, y), angle = task.goal_pose()
    assert task.quality(*alpha_beta(task, (x, y), angle)).item() == pytest.approx(1.0, abs=1e-12)
    tx, ty = task.target.position  # the pose turned half round the target's centre: the same assembly
    assert task.quality(*alpha_beta(task, (2 * tx - x, 2 * ty - y), angle + math.pi)).item() == pytest.approx(1.0)
    for delta in (10.0, 30.0, 60.0):  # turned in place: α moves by −δ, β stays, so q = |cos δ|
        q = task.quality(*alpha_beta(task, (x, y), angle + math.radians(delta))).item()
        assert q == pytest.approx(math.cos(math.radians(delta)), abs=1e-12)
    (ca, sa), (cb, sb) = task.goal_directions()
    assert ca**2 + sa**2 == pytest.approx(1.0) and cb**2 + sb**2 == pytest.approx(1.0)


def test_the_goal_poses_of_the_tasks_are_the_assemblies_their_files_describe():
    # target 60 x 210 centred at (600, 400), long axis vertical; box 60 x 150
    assert task_preset("t").goal_pose() == ((495.0, 400.0), math.pi / 2)  # end-on against the left side
    assert task_preset("l").goal_pose() == ((555.0, 535.0), math.pi / 2)  # across the top end, flush right
    assert task_preset("line").goal_pose() == ((600.0, 580.0), 0.0)  # on the top end, long axes in line
    t = task_preset("t")
    assert t.updated({"goal.face": "bottom", "goal.angle_deg": 0.0}).goal_pose() == ((600.0, 220.0), 0.0)
    turned = t.updated({"target.angle_deg": 90.0})  # the target turned a quarter: its left face looks down
    (x, y), a = turned.goal_pose()
    assert (x, y) == pytest.approx((600.0, 295.0)) and a == pytest.approx(math.pi)


def test_the_t_quality_is_the_papers_formula_to_the_last_bit():
    a, b = np.random.default_rng(0).uniform(-math.pi, math.pi, (2, 10_000))
    assert np.array_equal(task_preset("t").quality(a, b), np.abs(np.sin(a) * np.cos(b)))
    line = task_preset("line")  # the line's goal directions are axis-aligned too: |sin α|·|sin β|
    assert np.allclose(line.quality(a, b), np.abs(np.sin(a) * np.sin(b)), rtol=0, atol=1e-15)


def test_the_t_task_steps_the_world_recorded_before_the_task_layer():
    """``tests/data/t_task_stream.npz``: 200 steps of 6 worlds x 3 agents under seeded random pushes, recorded
    at commit b2c8b56 (before the task layer), when the T's bodies were env keys. Recorded and rerun on one
    machine the stream was identical to the bit; a tolerance here allows numpy's trigonometry to round
    differently on another CPU's vector units."""
    ref = np.load(DATA / "t_task_stream.npz")
    B, n = 6, 3
    env = BoxPushEnv(batch_size=B, n_agents=n, seed=7, task="t")
    g = torch.Generator().manual_seed(1)
    weights = torch.linspace(-1, 1, 76, dtype=torch.float64)
    td = env.reset()
    for t in range(200):
        td.set(("agents", "action"), torch.randint(0, 6, (B, n), generator=g))
        out, td = env.step_and_maybe_reset(td)
        nxt, ph = out["next"], env.physics
        obs = nxt["agents", "observation"][:, 0].double()
        assert np.array_equal(nxt["done"][:, 0].numpy(), ref["done"][t]), t
        got = {
            "pose": np.concatenate([ph.position, ph.angle[:, None]], 1),
            "obs_sum": obs.sum(-1).numpy(),
            "obs_dot": (obs @ weights).numpy(),
            "reward": nxt["agents", "reward"][:, 0, 0].double().numpy(),
            "score": nxt["info", "score"][:, 0].double().numpy(),
        }
        for key, value in got.items():
            np.testing.assert_allclose(value, ref[key][t], rtol=0, atol=1e-6, err_msg=f"{key} at step {t}")
    assert ref["done"].sum() == 21 and (ref["score"] > 0).sum() == 2  # the record ends episodes and scores


def push_into_the_goal(task: TaskConfig, gap: float = 2.0, speed: float = 5.0):
    """Put the box ``gap`` px short of its goal pose, moving into the goal face at ``speed`` px/s, and step
    once with two pushes that cancel (the two short ends). Returns the step's output."""
    env = BoxPushEnv(batch_size=1, n_agents=2, task=task)
    env.reset()
    (x, y), angle = env.goal_poses()[0][0], env.goal_poses()[1][0]  # a moving target's goal moves with it
    nx, ny = FACES[task.goal.face]
    c, s = math.cos(env.target_pose(0)[1]), math.sin(env.target_pose(0)[1])
    normal = np.array([c * nx - s * ny, s * nx + c * ny])  # the face's outward normal in the world
    pos = np.array([[x, y]]) + gap * normal
    env.physics.set_pose(np.array([0]), pos, np.array([angle]), velocity=-speed * normal[None])
    env._observe()
    td = TensorDict({("agents", "action"): torch.tensor([[0, 3]])}, batch_size=[1])
    return env.step(td)["next"]


@pytest.mark.parametrize("name", TASKS)
def test_a_box_slid_into_its_goal_pose_scores_100(name):
    out = push_into_the_goal(task_preset(name))
    assert out["info", "success"].item() and out["terminated"].item() and not out["info", "wall"].item()
    assert out["info", "score"].item() == pytest.approx(100.0, abs=0.1)


def test_the_t_pose_is_no_line_and_no_l():
    (x, y), angle = task_preset("t").goal_pose()
    line, l_task = task_preset("line"), task_preset("l")
    assert line.quality(*alpha_beta(line, (x, y), angle)).item() == pytest.approx(0.0, abs=1e-12)
    assert l_task.quality(*alpha_beta(l_task, (x, y), angle)).item() < 0.2


def test_obstacles_are_sensed_as_obstacles_and_touching_one_is_a_wall_contact():
    task = task_preset("t_obstacles")
    assert len(task.obstacles) == 3
    env = BoxPushEnv(batch_size=1, n_agents=1, task=task)
    env.reset()
    ox, oy = task.obstacles[0].position  # a 60 x 60 block; the box below it, upright, 40 px clear
    env.physics.set_pose(np.array([0]), np.array([[ox, oy - 30 - 75 - 40]]), np.array([0.0]))
    sectors = env.sensor.read(env.physics.position, env.physics.angle)[0]
    assert sectors[6] == OBSTACLE  # straight ahead (+y, 90°: sector 6 of 15°)
    env.physics.set_pose(
        np.array([0]), np.array([[ox, oy - 30 - 75 - 2]]), np.array([0.0]), velocity=np.array([[0.0, 5.0]])
    )
    env._observe()
    out = env.step(TensorDict({("agents", "action"): torch.tensor([[0]])}, batch_size=[1]))["next"]
    assert out["info", "wall"].item() and out["terminated"].item() and not out["info", "success"].item()
    assert out["info", "collision"].item() == -10.0


@pytest.mark.parametrize("name", TASKS)
def test_every_task_renders_its_bodies(name):
    from boxpush.env import render

    task = task_preset(name)
    env = BoxPushEnv(n_agents=2, task=task)
    env.reset()
    img = env.render(0, size=200)
    inner = img[10:-10, 10:-10].reshape(-1, 3)  # inside the wall border
    colours = {tuple(c) for c in inner}
    assert {render.BOX, render.TARGET} <= colours
    assert (render.WALL in colours) == bool(task.obstacles)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"box.size": [60.0, 0.0]}, "task.box.size must be positive"),
        ({"target.size": [-1.0, 210.0]}, "task.target.size must be positive"),
        ({"box.mass": 0.0}, "task.box.mass must be positive"),
        ({"goal.face": "front"}, "task.goal.face must be one of left, right, bottom, top, got 'front'"),
        ({"goal.offset": 200.0}, "task.goal.offset 200.0 puts the box beside the target's left face"),
        ({"start.jitter_px": -1.0}, "task.start.jitter_px must be >= 0"),
        ({"obstacles": [{"size": [60.0, 60.0], "position": [620.0, 400.0]}]}, "task.target overlaps task.obstacles[0]"),
        (
            {"obstacles": [{"size": [60.0, 60.0], "position": [470.0, 400.0]}]},
            "task.goal puts the box into task.obstacles[0]",
        ),
        (
            {"obstacles": [{"size": [50.0, 50.0], "position": [300.0, 300.0]}] * 2},
            "task.obstacles[0] overlaps task.obstacles[1]",
        ),
        # tilted 45°, the box meets the face's plane at one corner: 202 px along it, off the 210-px face
        ({"goal.angle_deg": 45.0, "goal.offset": 170.0}, "task.goal.offset 170.0 puts the box beside"),
        ({"targt.size": [1.0, 1.0]}, "task has no key 'targt.size'"),
    ],
)
def test_a_bad_task_is_refused_with_one_line_naming_the_key(changes, message):
    with pytest.raises(ConfigError, match=None) as err:
        task_preset("t").updated(changes)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"start.position": [900.0, 400.0]}, "task.start.position [900.0, 400.0] lies outside the arena"),
        ({"start.position": [60.0, 400.0]}, "lets the box touch a wall at reset"),
        ({"target.position": [790.0, 400.0]}, "task.target at [790.0, 400.0] does not lie inside the 800-px arena"),
        ({"obstacles": [{"size": [60.0, 60.0], "position": [200.0, 300.0]}]}, "lets the box touch task.obstacles[0]"),
        ({"start.position": [550.0, 400.0], "start.jitter_px": 0.0}, "lets the box touch task.target at reset"),
        ({"goal.face": "top", "target.position": [600.0, 640.0]}, "task.goal puts the box at"),
    ],
)
def test_a_task_that_does_not_fit_the_arena_is_refused(changes, message):
    task = task_preset("t").updated(changes)
    with pytest.raises(ConfigError, match=None) as err:
        check_in_arena(task, EnvConfig().arena_size)
    assert message in str(err.value)
    with pytest.raises(ConfigError):  # the env checks it too
        BoxPushEnv(task=task)


def test_a_tilted_goal_that_still_meets_the_face_is_accepted():
    tilted = task_preset("t").updated({"goal.angle_deg": 45.0, "goal.offset": 30.0})
    (x, y), angle = tilted.goal_pose()
    assert angle == pytest.approx(math.radians(45.0)) and x < 570.0


def test_networks_saved_before_the_task_layer_load_as_the_t_with_their_values():
    env, task = split_task(old_env_config(start_jitter_px=0.0))  # this old run trained without jitter
    assert env == asdict(EnvConfig())
    assert task == asdict(task_preset("t").updated({"start.jitter_px": 0.0}))


STUDY_TASKS = ("l", "t_obstacles")


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """One tiny train.py run per task in one folder, as a study's sweep holds them: (folder, stdout of each)."""
    folder = tmp_path_factory.mktemp("study")
    out = {}
    for name in STUDY_TASKS:
        proc = helpers.run_script(
            "train.py",
            f"task={name}",
            "env.n_agents=2",
            "train.n_seeds=2",
            "train.episodes=3",
            "train.eval_every_steps=0",
            "train.final_eval_episodes=1",
            "train.progress=false",
            f"hydra.run.dir={folder / name}",
            timeout=240,
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        out[name] = proc.stdout
    return folder, out


@pytest.mark.parametrize("name", STUDY_TASKS)
def test_train_py_trains_and_records_a_task(tiny_study, name):
    import json

    folder, stdout = tiny_study
    run = folder / name
    assert json.loads((run / "result.json").read_text())["task"] == name
    assert json.loads((run / "run.json").read_text())["config"]["task"]["name"] == name
    final = torch.load(run / "final_networks.pt", weights_only=True)
    assert final["task"] == asdict(task_preset(name))
    assert f"task: {name}" in stdout[name]


def test_the_study_report_gives_each_task_its_row_and_the_task_transfer_matrix(tiny_study, tmp_path):
    import csv

    from boxpush.studies import tasks

    folder, _ = tiny_study
    assert tasks.main([str(folder), "--out", str(tmp_path), "--transfer-episodes", "2"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "study.csv")))
    assert [(r["task"], r["n_agents"], r["replicas"]) for r in rows] == [("l", "2", "2"), ("t_obstacles", "2", "2")]
    for r in rows:  # the row's mean is its replicas' (result.json), its interval around it
        scores = [
            float(x["final_score"]) for x in csv.DictReader(open(tmp_path / "replicas.csv")) if x["task"] == r["task"]
        ]
        assert float(r["final_score_mean"]) == pytest.approx(np.mean(scores), abs=1e-3)
        assert float(r["ci95_low"]) <= float(r["final_score_mean"]) <= float(r["ci95_high"])
        assert float(r["late_success"]) + float(r["late_wall"]) + float(r["late_timeout"]) == pytest.approx(1.0)
    cells = list(csv.DictReader(open(tmp_path / "transfer_n2.csv")))
    assert {(c["train_task"], c["test_task"]) for c in cells} == {(a, b) for a in STUDY_TASKS for b in STUDY_TASKS}
    assert all(c["kept_replicas"] == "1" and c["episodes"] == "2" for c in cells)  # half of 2, 2 episodes
    for name in ("study.png", "transfer_n2.png", "l_n2.gif", "t_obstacles_n2.gif"):
        assert (tmp_path / name).stat().st_size > 0
    assert not list(tmp_path.glob("*.mp4"))


def fresh_state(env: BoxPushEnv) -> torch.Tensor:
    """The observation recomputed from the physics and the targets, bypassing every cache."""
    ph = env.physics
    return env._state(ph.position, ph.angle, ph.angular_velocity, ph.velocity[:, 0], env.targets)[0]


def test_a_moving_target_is_drawn_per_episode_and_every_cached_state_matches_the_world():
    task = task_preset("t_moving_target")
    env = BoxPushEnv(batch_size=32, n_agents=2, seed=0, task=task)
    assert BoxPushEnv(task="t").targets is None  # a fixed target keeps the paper's path
    td = env.reset()
    (xy, angle), target = env.targets, task.target
    assert np.abs(xy - target.position).max() <= target.jitter_px and len(np.unique(xy[:, 0])) == 32
    assert np.abs(np.degrees(angle) - target.angle_deg).max() <= target.jitter_deg
    for i in (0, 17):  # the physics' target body is where the env says
        body = env.physics.target_bodies[i]
        assert np.allclose([body.position.x - env.physics.offsets[i, 0], body.position.y], xy[i])
        assert body.angle == pytest.approx(angle[i])
    assert torch.equal(td["agents", "observation"][:, 0], fresh_state(env))
    g = torch.Generator().manual_seed(0)
    moved = 0
    for _ in range(80):
        before = env.targets[0].copy()
        td.set(("agents", "action"), torch.randint(0, 6, (32, 2), generator=g))
        out, td = env.step_and_maybe_reset(td)
        done = out["next", "done"][:, 0].numpy()
        # a finished world gets a new target with its new start; the others keep theirs
        assert np.array_equal(env.targets[0][~done], before[~done])
        moved += int((env.targets[0][done] != before[done]).any(-1).sum())
        assert torch.equal(td["agents", "observation"][:, 0], fresh_state(env))
    assert moved > 10


def test_the_goal_moves_with_the_target_and_a_box_slid_into_it_scores_100():
    task = task_preset("t_moving_target")
    env = BoxPushEnv(batch_size=4, n_agents=2, seed=3, task=task)
    env.reset()
    goal, goal_angle = env.goal_poses()
    ta = env.targets[1]
    normal = -np.stack([np.cos(ta), np.sin(ta)], axis=1)  # the left face's outward normal, turned with the target
    env.physics.set_pose(np.arange(4), goal + 2.0 * normal, goal_angle, velocity=-5.0 * normal)
    env._observe()
    out = env.step(TensorDict({("agents", "action"): torch.tensor([[0, 3]] * 4)}, batch_size=[4]))["next"]
    assert out["info", "success"].all()
    assert out["info", "score"].min().item() == pytest.approx(100.0, abs=0.1)


def test_a_moving_targets_worlds_save_restore_and_subset_exactly():
    env = BoxPushEnv(batch_size=6, n_agents=2, seed=1, task="t_moving_target")
    td = env.reset()
    g = torch.Generator().manual_seed(2)
    for _ in range(30):
        td.set(("agents", "action"), torch.randint(0, 6, (6, 2), generator=g))
        _, td = env.step_and_maybe_reset(td)
    saved = env.world_state()
    twin = BoxPushEnv(batch_size=6, n_agents=2, seed=99, task="t_moving_target")
    twin.load_world_state(saved)
    assert all(np.array_equal(a, b) for a, b in zip(twin.targets, env.targets))
    assert torch.equal(twin.observe()["agents", "observation"], env.observe()["agents", "observation"])
    sub = env.subset([4, 1])
    assert np.array_equal(sub.targets[0], env.targets[0][[4, 1]])
    assert torch.allclose(sub.observe()["agents", "observation"], env.observe()["agents", "observation"][[4, 1]])
    frame = env.render(4)  # drawn where world 4's target stands
    from boxpush.env import render

    (x, y), _ = env.target_pose(4)
    row, col = round((800 - y) / 2), round(x / 2)
    assert tuple(frame[row, col]) == render.TARGET


def test_the_scripted_team_follows_a_moving_target():
    env = BoxPushEnv(batch_size=16, n_agents=4, seed=5, task="t_moving_target")
    from boxpush.env.episodes import run_episodes
    from boxpush.env.scripted import ScriptedTeam

    team = ScriptedTeam(env)
    res = run_episodes(env, team, episodes_per_world=1)
    assert (res["score"] >= 80).float().mean() >= 0.8


def test_the_adapters_take_a_task():
    pytest.importorskip("pettingzoo")
    from boxpush.adapters.pettingzoo_env import parallel_env

    pz = parallel_env(n_agents=2, task="l")
    observations, _ = pz.reset(seed=0)
    assert pz.world.task.name == "l" and len(observations) == 2
    with pytest.raises(ConfigError, match="unknown task"):
        parallel_env(n_agents=2, task="u")


def old_env_config(**values) -> dict:
    """An env config as saved before the task layer: the T's bodies among the env keys."""
    old = asdict(EnvConfig())
    old.update(
        box_size=[60.0, 150.0],
        box_mass=1.0,
        target_size=[60.0, 210.0],
        target_position=[600.0, 400.0],
        target_angle_deg=0.0,
        start_position=[200.0, 200.0],
        start_angle_deg=0.0,
        start_jitter_px=20.0,
        start_jitter_deg=10.0,
    )
    return {**old, **values}


def test_a_run_saved_before_the_task_layer_is_refused_as_another_release(tmp_path):
    """Such a run's configuration holds the T's bodies among its env keys and has no task group: no setting
    of this release matches it, so the refusal names the release, not a setting to change."""
    from boxpush.training.checkpoint import CheckpointError
    from boxpush.training.run_folder import config_diffs, refuse_other_configuration

    current = {"env": asdict(EnvConfig()), "task": asdict(task_preset("t")), "seed": 0}
    diffs = config_diffs({"env": old_env_config(), "seed": 0}, current)
    assert "task.name: absent -> 't'" in diffs
    with pytest.raises(
        CheckpointError, match=r"holds a run of another boxpush release \(its configuration has no task\."
    ):
        refuse_other_configuration(tmp_path, diffs)
    refuse_other_configuration(tmp_path, config_diffs(current, current))  # the same configuration: no refusal


def test_a_moving_targets_poses_go_through_a_checkpoint(tmp_path):
    from boxpush.training import checkpoint as ckpt

    env = BoxPushEnv(batch_size=3, n_agents=2, seed=4, task="t_moving_target")
    env.reset()
    ckpt.save_checkpoint({"env": env.world_state()}, tmp_path)
    state = ckpt.load_checkpoint(tmp_path)["env"]  # weights_only: tensors and plain data only
    twin = BoxPushEnv(batch_size=3, n_agents=2, seed=0, task="t_moving_target")
    twin.load_world_state(state)
    assert all(np.array_equal(a, b) for a, b in zip(twin.targets, env.targets))
