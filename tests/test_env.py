"""The world: TorchRL contract, physics numbers of the paper, the T score, contacts, sensor, rewards."""

import math
from dataclasses import asdict

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import EnvBase
from torchrl.envs.utils import check_env_specs

from boxpush.env import BoxPushEnv, ConfigError, EnvConfig, RewardConfig, geometry, reward_preset, task_preset
from boxpush.env.episodes import run_episodes
from boxpush.env.rewards import TERMS, reward_terms
from boxpush.env.schema import OBS_SCALARS, recorded_env
from boxpush.env.scripted import ScriptedTeam
from boxpush.env.sensing import OBSTACLE, TARGET


def place(env, x, y, angle_deg, index=0):
    env.physics.set_pose(np.array([index]), np.array([[x, y]], dtype=float), np.array([math.radians(angle_deg)]))
    env._observe()


def step(env, actions):
    td = TensorDict(
        {("agents", "action"): torch.as_tensor(actions).reshape(env.batch_size[0], env.n_agents)},
        batch_size=env.batch_size,
    )
    return env.step(td)["next"]


@pytest.mark.parametrize("B", [1, 8])
@pytest.mark.parametrize("n", [1, 8])
def test_check_env_specs(B, n):
    check_env_specs(BoxPushEnv(batch_size=B, n_agents=n), seed=0)


def test_shapes_follow_the_contract():
    env = BoxPushEnv(batch_size=3, n_agents=5)
    td = env.rand_step(env.reset())
    assert td["agents", "observation"].shape == (3, 5, 76)
    assert td["next", "agents", "reward"].shape == (3, 5, 1)
    assert td["next", "done"].shape == (3, 1) and td["next", "agents", "done"].shape == (3, 5, 1)
    assert td["next", "info", "score"].shape == (3, 1)
    # every agent sees the same state and gets the same reward
    assert (td["agents", "observation"] == td["agents", "observation"][:, :1]).all()
    assert BoxPushEnv(obs_scalars=["alpha", "omega", "v"]).observation_spec["agents", "observation"].shape[-1] == 75


@pytest.mark.parametrize("dropped", ["alpha", "beta", "omega", "v"])
def test_a_75_input_state_is_the_76_input_state_without_the_dropped_scalar(dropped):
    kept = [x for x in OBS_SCALARS if x != dropped]
    states = []
    for scalars in (list(OBS_SCALARS), kept):
        env = BoxPushEnv(batch_size=3, n_agents=2, seed=5, obs_scalars=scalars)
        td = env.reset()
        gen = torch.Generator().manual_seed(1)
        for _ in range(4):  # a few pushes, so that ω and v are not 0
            td["agents", "action"] = torch.randint(0, 6, (3, 2), generator=gen)
            td = env.step(td)["next"]
        states.append(td["agents", "observation"])
    full, cut = states
    keep = [i for i in range(full.shape[-1]) if i != 72 + OBS_SCALARS.index(dropped)]
    assert cut.shape[-1] == 75 and torch.equal(cut, full[..., keep])
    assert full[..., 72 + OBS_SCALARS.index(dropped)].abs().sum() > 0  # the dropped value carried something


@pytest.mark.parametrize("scalars", [["alpha", "alpha"], ["gamma"], ["beta", "speed"]])
def test_obs_scalars_outside_the_four_or_repeated_are_refused(scalars):
    with pytest.raises(ConfigError, match="env.obs_scalars must list each of alpha, beta, omega, v at most once"):
        EnvConfig(obs_scalars=scalars)


def test_a_layout_recorded_with_include_beta_reads_as_its_scalars():
    assert recorded_env({"n_sectors": 24, "include_beta": False}) == {
        "n_sectors": 24,
        "obs_scalars": ["alpha", "omega", "v"],
    }
    assert (
        recorded_env({"include_beta": True})["obs_scalars"]
        == list(OBS_SCALARS)
        == EnvConfig().obs_layout()["obs_scalars"]
    )


def rollout(seed, steps=60):
    env = BoxPushEnv(batch_size=4, n_agents=3, seed=seed)
    gen = torch.Generator().manual_seed(123)  # the same actions for both seeds: only the env differs
    td = env.reset()
    obs = [td["agents", "observation"].clone()]
    for _ in range(steps):
        td.set(("agents", "action"), torch.randint(0, 6, (4, 3), generator=gen))
        out, td = env.step_and_maybe_reset(td)
        obs.append(out["next", "agents", "observation"].clone())
    return torch.stack(obs)


def test_same_seed_same_rollout_other_seed_differs():
    a, b, c = rollout(1), rollout(1), rollout(2)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)


def test_short_side_push_translates_along_long_axis_without_turning():
    env = BoxPushEnv(n_agents=1)
    env.reset()
    place(env, 400, 400, 0)
    step(env, [0])  # region 1: the +y short side, pushing towards −y
    v, w = env.physics.velocity[0], env.physics.angular_velocity[0]
    assert np.allclose(v, [0.0, -1.0], atol=1e-12) and abs(w) < 1e-12
    assert np.allclose(env.physics.position[0], [400, 399], atol=1e-9)  # 1 px/s for 1 s


def test_long_side_push_turns_by_about_one_degree_per_second():
    env = BoxPushEnv(n_agents=1)
    env.reset()
    place(env, 400, 400, 0)
    step(env, [1])  # region 2: +x side, 37.5 px above the centre
    v, w = env.physics.velocity[0], env.physics.angular_velocity[0]
    assert np.allclose(v, [-1.0, 0.0], atol=1e-12)
    assert math.degrees(w) == pytest.approx(37.5 / 2175 * 180 / math.pi, rel=1e-9)
    assert math.degrees(w) == pytest.approx(0.99, abs=0.005)


def test_the_box_angular_speed_is_reported_after_each_step():
    """``("info", "angular_speed")`` is |ω| in rad/s after the step: 0 at a reset and for a push through the
    centre, 37.5 / 2175 rad/s per long-side push (above), whatever its sense."""
    env = BoxPushEnv(n_agents=2, batch_size=2)
    td = env.reset()
    assert torch.equal(td["info", "angular_speed"], torch.zeros(2, 1))
    for world in (0, 1):
        place(env, 400, 400, 0, index=world)
    speed = step(env, [[1, 1], [0, 0]])["info", "angular_speed"].squeeze(-1)  # world 0 turns, world 1 does not
    assert speed[0].item() == pytest.approx(2 * 37.5 / 2175, rel=1e-6) and speed[1].item() < 1e-9
    assert speed.tolist() == pytest.approx(np.abs(env.physics.angular_velocity).tolist(), rel=1e-6)


def test_pushes_of_a_team_add_up_and_opposite_pushes_cancel():
    env = BoxPushEnv(n_agents=4)
    env.reset()
    place(env, 400, 400, 30)
    step(env, [1, 1, 1, 3])  # three turn-and-push on the +x side, one straight push on the −y side
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    local = np.array([-3.0, 1.0])
    assert np.allclose(env.physics.velocity[0], [c * local[0] - s * local[1], s * local[0] + c * local[1]], atol=1e-12)
    assert env.physics.angular_velocity[0] == pytest.approx(3 * 37.5 / 2175)
    env2 = BoxPushEnv(n_agents=2)
    env2.reset()
    place(env2, 400, 400, 0)
    step(env2, [1, 4])  # +x side upper (turns +) and −x side lower (turns +): spin adds, pushes cancel
    assert np.allclose(env2.physics.velocity[0], [0, 0], atol=1e-12)
    assert env2.physics.angular_velocity[0] == pytest.approx(2 * 37.5 / 2175)


def test_perfect_t_scores_100_and_a_30_degree_turn_scores_the_formula():
    env = BoxPushEnv(n_agents=1)
    env.reset()
    (x, y), ang = env.task.goal_pose()
    assert (x, y) == (495, 400) and ang == pytest.approx(math.pi / 2)
    place(env, x - 0.5, y, 90)
    out = step(env, [0])  # at 90°, region 1 pushes towards +x: into the target
    assert out["info", "success"].item() and out["terminated"].item()
    assert out["info", "score"].item() == pytest.approx(100.0, abs=0.5)
    assert out["info", "goal"].item() == pytest.approx(out["info", "score"].item(), abs=1e-4)

    env.reset()
    half_diag_x = 0.5 * (60 * abs(math.cos(math.radians(120))) + 150 * abs(math.sin(math.radians(120))))
    place(env, 570 - half_diag_x - 0.5, 400, 120)
    out = step(env, [0])
    assert out["info", "success"].item()
    pos, a, target = env.physics.position[0], env.physics.angle[0], np.array([600.0, 400.0])
    alpha, beta = geometry.alpha(pos, a, target), geometry.beta(pos, target, 0.0)
    expected = 100 * abs(math.sin(alpha)) * abs(math.cos(beta))  # the paper's Eq. 9
    assert out["info", "score"].item() == pytest.approx(float(expected), abs=1e-3)
    assert out["info", "score"].item() == pytest.approx(100 * math.sin(math.radians(120)), abs=3.0)


@pytest.mark.parametrize(
    "x, y, team",
    [
        (40, 400, [1, 2] * 4),  # left wall: regions 2 + 3 push the +x side straight towards −x
        (760, 400, [4, 5] * 4),  # right wall: regions 5 + 6 push towards +x
        (400, 85, [0] * 8),  # bottom wall: region 1 pushes towards −y
        (400, 715, [3] * 8),  # top wall: region 4 pushes towards +y
    ],
)
def test_each_wall_contact_is_detected_and_penalised(x, y, team):
    env = BoxPushEnv(n_agents=8)
    env.reset()
    place(env, x, y, 0)
    for _ in range(20):
        out = step(env, team)
        if out["done"].item():
            break
    assert out["info", "wall"].item() and out["terminated"].item() and not out["info", "success"].item()
    assert out["info", "collision"].item() == -10.0
    assert out["info", "score"].item() == 0.0


def test_wall_contact_can_continue_with_the_penalty():
    env = BoxPushEnv(n_agents=8, on_wall="continue")
    env.reset()
    place(env, 400, 85, 0)
    hits = 0
    for _ in range(6):
        out = step(env, [0] * 8)
        hits += int(out["info", "wall"].item())
        assert not out["done"].item()
    assert hits >= 3  # the box rests against the wall and is penalised every step it touches


def test_step_cap_truncates_without_goal_reward():
    env = BoxPushEnv(n_agents=2, max_steps=5)
    env.reset()
    for _ in range(5):
        out = step(env, [0, 3])  # opposite pushes: the box stays put
    assert out["truncated"].item() and not out["terminated"].item() and out["info", "score"].item() == 0


def test_sensor_sees_walls_and_target_in_the_expected_sectors():
    env = BoxPushEnv()
    sectors = lambda x, y, a: env.sensor.read(np.array([[x, y]], float), np.array([math.radians(a)]))[0].tolist()
    # left wall face at x = 1, 149 px away: seen within ±acos(149/200) = ±41.8° of 180°, sectors 9..14
    s = sectors(150, 400, 0)
    assert [k for k, v in enumerate(s) if v == OBSTACLE] == [9, 10, 11, 12, 13, 14]
    assert TARGET not in s
    # target face at x = 570, 170 px ahead, ±105 px tall: seen within ±31.7° of 0°
    s = sectors(400, 400, 0)
    assert [k for k, v in enumerate(s) if v == TARGET] == [0, 1, 2, 21, 22, 23] and OBSTACLE not in s
    # in the box frame: turning the box by +90° moves what it sees by −6 sectors
    s = sectors(400, 400, 90)
    assert [k for k, v in enumerate(s) if v == TARGET] == [15, 16, 17, 18, 19, 20]
    # the start pose sees only the two walls at exactly 199 px, around 180° and 270°
    s = sectors(200, 200, 0)
    assert sorted(k for k, v in enumerate(s) if v == OBSTACLE) == [11, 12, 17, 18]
    # target wins over an obstacle in the same sector
    s = sectors(650, 400, 0)  # right wall face 149 px to the right, target in front of it (to the left)
    assert s[0] == OBSTACLE and s[12] == TARGET


def test_reward_terms_sign_and_size():
    cfg = RewardConfig()
    z = np.zeros(1)
    f = np.zeros(1, dtype=bool)
    t = reward_terms(cfg, z + 300, z + 290, z, z, z, f, f)
    assert list(t) == [*TERMS, "total", "score"]  # a term missing from TERMS would be left out of the total
    assert t["distance"].item() == pytest.approx(0.2)
    assert t["rotation"].item() == pytest.approx((1 - 0.98) * 0.1)
    t = reward_terms(cfg, z, z, z, z + math.radians(20), z, f, f)
    assert t["rotation"].item() == pytest.approx((math.cos(math.radians(20)) - 0.98) * 0.1) and t["rotation"].item() < 0
    t = reward_terms(cfg, z, z, z, z + math.radians(11), z, f, f)
    assert t["rotation"].item() > 0  # below acos(0.98) = 11.5° the regulation reward is positive
    t = reward_terms(cfg, z, z, z, z, z, ~f, f)
    assert t["collision"].item() == -10 and t["total"].item() == pytest.approx(-10 + 0.002)
    t = reward_terms(reward_preset("no_rotation"), z, z, z, z + 1.0, z, f, f)
    assert t["rotation"].item() == 0


def test_env_reward_is_the_sum_of_its_terms_and_closer_is_positive():
    env = BoxPushEnv(n_agents=8)
    env.reset()
    out = step(env, [4] * 8)  # region 5 pushes the −x side: towards +x, towards the target
    info = out["info"]
    assert info["distance"].item() > 0
    total = sum(info[k].item() for k in TERMS)
    assert out["agents", "reward"][0, 0, 0].item() == pytest.approx(total, abs=1e-5)


def test_partial_reset_only_resets_finished_worlds():
    still = task_preset("t").updated({"start.jitter_px": 0.0, "start.jitter_deg": 0.0})  # the exact start pose
    env = BoxPushEnv(batch_size=3, n_agents=1, max_steps=3, task=still)
    td = env.reset()
    place(env, 400, 400, 0, index=1)
    env.steps[1] = 1  # world 1 is one step behind: it truncates first, alone
    before = env.physics.position.copy()
    for _ in range(2):
        td.set(("agents", "action"), torch.tensor([[0], [0], [0]]))
        out, td = env.step_and_maybe_reset(td)
    assert out["next", "truncated"].squeeze(-1).tolist() == [False, True, False]
    assert np.allclose(env.physics.position[1], [200, 200])  # reset to the start pose
    assert np.allclose(env.physics.position[[0, 2]], before[[0, 2]] + [0, -3])  # 1 px/s, for 2 + 1 s
    assert env.steps.tolist() == [2, 0, 2]


def test_a_reset_keeps_the_final_observation_of_the_finished_episode():
    # Regression: a partial reset once wrote the new start into the tensor the step had handed out as its
    # ("next", observation), so a stored truncated transition bootstrapped on the wrong state.
    env = BoxPushEnv(batch_size=3, n_agents=2, max_steps=3, seed=0)
    td = env.reset()
    td.set(("agents", "action"), torch.tensor([[0, 2]] * 3))
    for reset in (env.maybe_reset, lambda t: EnvBase.maybe_reset(env, t)):  # ours and TorchRL's generic one
        env.steps[:] = torch.tensor([0, 2, 0])  # world 1 truncates on the next step, alone
        out = env.step(td)
        final = out["next", "agents", "observation"].clone()
        assert out["next", "truncated"].squeeze(-1).tolist() == [False, True, False]
        after = reset(env._step_mdp(out))
        assert torch.equal(out["next", "agents", "observation"], final)
        assert not torch.equal(after["agents", "observation"][1], final[1])  # world 1 starts anew


@pytest.mark.parametrize("on_wall, extra", [("end", False), ("continue", False), ("end", True)])
def test_fast_step_and_maybe_reset_equals_torchrl_generic_path(on_wall, extra):
    """BoxPushEnv.step_and_maybe_reset skips TorchRL's step bookkeeping and maybe_reset its generic merge; the
    results must be TorchRL's generic step, step_mdp and maybe_reset's, leaf for leaf. ``extra``: the
    tensordict also holds a key the env does not know (a policy's Q-values), which step_mdp carries to the
    next root: that case takes TorchRL's own path."""
    make = lambda: BoxPushEnv(batch_size=16, n_agents=3, max_steps=12, on_wall=on_wall, seed=5)
    fast, generic = make(), make()
    td_f, td_g = fast.reset(), generic.reset()
    gen = torch.Generator().manual_seed(0)
    resets = 0
    for _ in range(60):
        action = torch.randint(0, 6, (16, 3), generator=gen)
        td_f.set(("agents", "action"), action)
        td_g.set(("agents", "action"), action.clone())
        if extra:
            q = torch.rand(16, 3, 6, generator=gen)
            td_f.set(("agents", "action_value"), q)
            td_g.set(("agents", "action_value"), q.clone())
        assert fast._plain_step(td_f) is not extra
        out_f, td_f = fast.step_and_maybe_reset(td_f)
        out_g = EnvBase.step(generic, td_g)
        td_g = EnvBase.maybe_reset(generic, generic._step_mdp(out_g))
        resets += int(out_f["next", "done"].sum())
        for a, b in ((out_f, out_g), (td_f, td_g)):
            assert set(a.keys(True, True)) == set(b.keys(True, True))
            for k in a.keys(True, True):
                assert torch.equal(a[k], b[k]), k
        # the next root is a tensordict of its own: an action set in it does not reach the stored step
        assert td_f.get("agents") is not out_f.get(("next", "agents"))
    assert resets >= 16  # every world restarted at least about once


def test_only_the_envs_own_tensordicts_take_the_plain_step():
    """Entries the env does not know (even ones that are no tensor leaf) send a step TorchRL's generic way,
    which carries them to the next root; so does a tensordict of another shape."""
    from tensordict import NonTensorData

    env = BoxPushEnv(batch_size=3, n_agents=2, seed=0)
    td = env.reset()
    td.set(("agents", "action"), torch.zeros(3, 2, dtype=torch.int64))
    assert env._plain_step(td)
    for key, value in [
        ("note", NonTensorData("a note", batch_size=[3])),
        ("empty", TensorDict({}, batch_size=[3])),
        (("agents", "chosen_action_value"), torch.zeros(3, 2, 1)),
    ]:
        other = td.clone()
        other.set(key, value)
        assert not env._plain_step(other), key
        _, root = env.step_and_maybe_reset(other)
        assert key in root.keys(True), key
    assert not env._plain_step(td[:2])


def test_restart_states_computed_by_the_step_equal_the_physics_read_back():
    """A finishing step computes its worlds' next start states ahead, before the boxes are placed: they must
    be the states the physics reports after placing, bit for bit, whether maybe_reset or reset follows."""
    env = BoxPushEnv(batch_size=16, n_agents=3, max_steps=5, seed=1)
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    restarted = 0
    for t in range(30):
        td.set(("agents", "action"), torch.randint(0, 6, (16, 3), generator=gen))
        if t % 3 == 2:  # a plain step, then the generic reset of the finished worlds
            out = env.step(td)
            td = EnvBase.maybe_reset(env, env._step_mdp(out))
        else:
            out, td = env.step_and_maybe_reset(td)
        restarted += int(out["next", "done"].sum())
        cached = env._now
        fresh = env._observe()
        assert torch.equal(td["agents", "observation"][:, 0], fresh[0])
        assert np.array_equal(cached.dist, fresh[1]) and np.array_equal(cached.alpha, fresh[2])
    assert restarted >= 32
    # a restart drawn by a step that no reset followed is dropped: the next step's finished worlds get their own
    env.steps[:] = 4
    env.step(td)
    assert env._now.pending_restart is not None and env._now.pending_restart.index.size == 16
    env.steps[:] = torch.tensor([4] + [0] * 15)
    out = env.step(td)
    assert env._now.pending_restart.index.tolist() == [0]
    env.maybe_reset(env._step_mdp(out))
    assert env.steps.tolist() == [0] + [1] * 15 and env._now.pending_restart is None


def test_scripted_team_solves_the_task_and_random_teams_rarely_score():
    env = BoxPushEnv(batch_size=40, n_agents=4, seed=3)
    scripted = run_episodes(env, ScriptedTeam(env))
    gen = torch.Generator().manual_seed(3)  # its own draws: the global RNG's state depends on the tests before
    rnd = run_episodes(env, lambda td: torch.randint(0, 6, (40, 4), generator=gen), episodes_per_world=3)
    good = (scripted["score"] >= 80).float().mean().item()
    lucky = (rnd["score"] > 50).float().mean().item()
    print(f"scripted: score>=80 in {good:.0%}, mean {scripted['score'].mean():.1f}; random: score>50 in {lucky:.0%}")
    assert good >= 0.8
    assert lucky <= 0.15 and rnd["score"].mean() < 15


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_agents": 0}, "n_agents"),
        ({"substeps": 0}, "substeps"),
        ({"on_wall": "bounce"}, "on_wall"),
        ({"max_steps": 0}, "max_steps"),
    ],
)
def test_bad_settings_fail_at_construction(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        BoxPushEnv(**kwargs)


def test_unknown_reward_preset_and_bad_actions_are_refused():
    with pytest.raises(ConfigError, match="unknown reward preset"):
        BoxPushEnv(reward="nope")
    env = BoxPushEnv(batch_size=2, n_agents=2)
    env.reset()
    for bad in ([[0, 6], [0, 0]], [[-1, 0], [0, 0]]):
        with pytest.raises(ValueError, match="0..5"):
            step(env, bad)
    with pytest.raises(ValueError, match="batch_size"):
        BoxPushEnv(batch_size=0)


def test_render_shows_box_target_and_agents():
    env = BoxPushEnv(n_agents=3)
    env.reset()
    img = env.render(0, actions=torch.tensor([0, 1, 1]))
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    from boxpush.env import render

    assert {render.BOX, render.TARGET, render.AGENT, render.WALL} <= colours
    place(env, 300, 300, 45)
    assert not np.array_equal(img, env.render(0))


def test_a_seed_set_after_an_episode_ended_decides_the_next_start():
    """A finishing step draws the next starts ahead; reseeding must drop them, so that set_seed(s) then
    reset() starts where a fresh env with seed s starts (found by the PettingZoo adapter's seed test)."""
    cfg = EnvConfig()
    env = BoxPushEnv(cfg, batch_size=1, n_agents=2, seed=0)
    td = env.reset()
    for _ in range(200):
        td["agents", "action"] = torch.zeros(1, 2, dtype=torch.int64)  # push one side until a wall ends it
        out = env.step(td)
        if bool(out["next", "done"].all()):
            break
        td = out["next"]
    assert bool(out["next", "done"].all())
    env.set_seed(5)
    again = env.reset()["agents", "observation"]
    fresh = BoxPushEnv(cfg, batch_size=1, n_agents=2, seed=5).reset()["agents", "observation"]
    assert torch.equal(again, fresh)


def test_a_world_loaded_right_after_a_wall_ended_its_episode_steps_like_the_original():
    """A box that touched a wall and was placed back at the start must keep no contact from the old
    episode: a resume right after such a step (a fresh space, no cached contacts) continues bit for bit."""
    torch.manual_seed(0)
    env = BoxPushEnv(batch_size=8, n_agents=3, seed=0)
    td = env.reset()
    actions = lambda: torch.randint(0, 6, (8, 3))
    ended = 0
    for _ in range(400):
        td["agents", "action"] = actions()
        out, td = env.step_and_maybe_reset(td)
        ended = int((out["next", "done"].squeeze(-1) & (out["next", "info", "collision"].squeeze(-1) < 0)).sum())
        if ended:
            break
    assert ended  # this step ended an episode at a wall; its world was just placed back at the start
    copy = BoxPushEnv(batch_size=8, n_agents=3, seed=0)
    copy.load_world_state(env.world_state())
    td_copy = copy.observe()
    for _ in range(30):
        a = actions()
        td["agents", "action"], td_copy["agents", "action"] = a, a.clone()
        out, td = env.step_and_maybe_reset(td)
        out_copy, td_copy = copy.step_and_maybe_reset(td_copy)
        assert np.array_equal(env.physics.position, copy.physics.position)
        assert torch.equal(out["next", "agents", "observation"], out_copy["next", "agents", "observation"])


def _rollout(
    restore_every_step: bool, on_wall: str, team_speed: float | None, steps: int, task: str = "t"
) -> np.ndarray:
    """Observations (terminal ones too) and rewards of a 32-world, 4-agent rollout, one row per step; with
    ``restore_every_step`` the world is rebuilt from its saved state before each step, as a resume does."""
    g = torch.Generator().manual_seed(0)
    env = BoxPushEnv(EnvConfig(on_wall=on_wall), batch_size=32, n_agents=4, seed=0, task=task)
    team = ScriptedTeam(env, max_speed=team_speed) if team_speed else None
    td, rows = env.reset(), []
    for _ in range(steps):
        if restore_every_step:
            env.load_world_state(env.world_state())
        random = torch.randint(0, 6, (32, 4), generator=g)
        noisy = torch.rand(32, 4, generator=g) < 0.1
        td["agents", "action"] = random if team is None else torch.where(noisy, random, team(td))
        out, td = env.step_and_maybe_reset(td)
        if team is not None:
            team.episode_done(out["next", "done"].reshape(32))
        rows.append(torch.cat([out["next", "agents", "observation"].flatten(), out["next", "info", "total"].flatten()]))
    return torch.stack(rows).numpy()


@pytest.mark.parametrize(
    ("task", "on_wall", "team_speed", "old_divergence"),
    [
        ("t", "end", 8.0, 103),
        ("t", "continue", None, 21),
        ("t_obstacles", "end", 8.0, 28),
        ("t_moving_target", "end", 5.0, 137),
    ],
    ids=["near-the-target", "against-walls", "into-obstacles", "moving-target"],
)
def test_a_world_restored_at_every_step_steps_as_the_uninterrupted_one(task, on_wall, team_speed, old_divergence):
    """A resume rebuilds the boxes from their saved states, so the space forgets what chipmunk remembers
    of each box (pairs of overlapping bounding boxes with their narrow-phase starting points, cached contacts,
    the push-out of the last contact). The physics starts every step without that memory, so a world restored
    before every step gives the same observations and rewards bit for bit. The rollouts reach the states
    where it mattered: a slow scripted team (10 % random pushes) whose boxes linger near the target or run
    into the obstacles it does not know, and random pushes that lean boxes on walls with
    ``on_wall=continue``. Before the physics started each step afresh, they first differed at step
    ``old_divergence``."""
    steps = 300
    uninterrupted = _rollout(False, on_wall, team_speed, steps, task)
    restored = _rollout(True, on_wall, team_speed, steps, task)
    differing = np.flatnonzero((uninterrupted != restored).any(axis=1))
    assert differing.size == 0, (
        f"restored, it first differs at step {differing[0] + 1} (before the fix: {old_divergence})"
    )


def test_a_run_recorded_with_include_beta_resumes_under_obs_scalars():
    """A run folder written before obs_scalars records include_beta: true is today's default, false is β
    dropped; the resume check compares them as such, not as another release."""
    from boxpush.training.run_folder import config_diffs

    current = {"env": asdict(EnvConfig()), "seed": 0}
    old = {k: v for k, v in asdict(EnvConfig()).items() if k != "obs_scalars"}
    assert config_diffs({"env": {**old, "include_beta": True}, "seed": 0}, current) == []
    assert config_diffs({"env": {**old, "include_beta": False}, "seed": 0}, current) == [
        "env.obs_scalars: ['alpha', 'omega', 'v'] -> ['alpha', 'beta', 'omega', 'v']"
    ]


def test_episode_angular_speed_is_the_mean_of_the_steps_and_a_random_team_reports_it(tmp_path):
    """``run_episodes``' ``angular_speed`` is each episode's mean of the box's |ω| over its steps, as a loop
    over ``step_and_maybe_reset`` with the same pushes computes it; ``python -m boxpush.analysis.random_team``
    writes it with the score of every size asked for."""
    import json

    from boxpush.analysis.random_team import main as random_team

    B, n = 4, 3
    gen = torch.Generator().manual_seed(7)
    res = run_episodes(
        BoxPushEnv(batch_size=B, n_agents=n, seed=7), lambda td: torch.randint(0, 6, (B, n), generator=gen)
    )
    env, gen = BoxPushEnv(batch_size=B, n_agents=n, seed=7), torch.Generator().manual_seed(7)
    td, spin, steps, first = env.reset(), torch.zeros(B, dtype=torch.float64), torch.zeros(B), {}
    while len(first) < B:
        td.set(("agents", "action"), torch.randint(0, 6, (B, n), generator=gen))
        out, td = env.step_and_maybe_reset(td)
        spin += out["next", "info", "angular_speed"].reshape(B).double()
        steps += 1
        for w in out["next", "done"].reshape(B).nonzero().flatten().tolist():
            first.setdefault(w, (spin[w] / steps[w]).item())
        done = out["next", "done"].reshape(B)
        spin[done], steps[done] = 0, 0
    got = dict(zip(res["world"].tolist(), res["angular_speed"].tolist()))
    assert got == pytest.approx(first, rel=1e-12) and min(got.values()) > 0
    out = tmp_path / "random_team.json"
    assert random_team(["--sizes", "1", "2", "--worlds", "6", "--episodes-per-world", "2", "--out", str(out)]) == 0
    sizes = json.loads(out.read_text())["sizes"]
    assert [r["n_agents"] for r in sizes] == [1, 2] and all(r["episodes"] == 12 for r in sizes)
    for r in sizes:
        assert 0 <= r["score_mean"] <= 100 and 0 < r["angular_speed_mean"] < 5 and r["length_mean"] >= 1
