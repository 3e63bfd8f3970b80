"""Reward designs beyond the paper's: difference rewards (per-agent credit), potential-based shaping, goal only.

What is checked: the difference rewards against a hand computation and against teams without the agent
(the counterfactual worlds step exactly as such a team would), the shaping terms against their formula and
Ng et al.'s invariance on a small MDP, the per-agent rewards through the replay memory and the updates, the
records and a resumed run, and bad input at start-up.
"""

import csv
import math

import helpers
import numpy as np
import pytest
import torch

from boxpush.config import RunConfig
from boxpush.env import BoxPushEnv, ConfigError, EnvConfig, RewardConfig, geometry, reward_preset, task_preset
from boxpush.env.rewards import POTENTIALS, TERMS, shaping
from boxpush.learners.iql import IQLearners
from boxpush.learners.schema import IQLConfig, VDNConfig
from boxpush.training import checkpoint as ckpt
from boxpush.training.trainer import Trainer

STILL_T = task_preset("t").updated({"start.jitter_px": 0.0, "start.jitter_deg": 0.0})  # the start at (200, 200), 0°


def test_two_agents_pushing_towards_and_away_get_the_difference_rewards_of_the_formula():
    """Agent 0 pushes the box's −y end (towards the target, +y), agent 1 its +y end (away): the pushes cancel,
    the box stays, R = R_rot(0) = (1 − 0.98)·0.1. Without agent 0 the box would have moved 1 px away (1 N·s
    on 1 kg for 1 s), without agent 1 1 px towards; each D_i = R − R₋ᵢ by Eq. 6–7."""
    env = BoxPushEnv(EnvConfig(n_agents=2), "difference", batch_size=1, seed=0, task=STILL_T)
    td = env.reset()
    points, directions = geometry.push_regions(60.0, 150.0)
    toward, away = 3, 0  # region 4 (−y side, pushes +y) and region 1 (+y side, pushes −y)
    assert directions[toward].tolist() == [0.0, 1.0] and directions[away].tolist() == [0.0, -1.0]
    td.set(("agents", "action"), torch.tensor([[toward, away]]))
    out = env.step(td)
    reward = out["next", "agents", "reward"][0, :, 0].double()

    cfg = RewardConfig()
    (bx, by), (tx, ty) = (200.0, 200.0), (600.0, 400.0)

    def team_reward(y_new):  # the box at (200, y_new), still at angle 0
        d_old, d_new = math.hypot(tx - bx, ty - by), math.hypot(tx - bx, ty - y_new)
        a_old, a_new = math.atan2(ty - by, tx - bx), math.atan2(ty - y_new, tx - bx)
        return (d_old - d_new) * cfg.distance + (math.cos(a_new - a_old) - cfg.rotation_offset) * cfg.rotation

    R = team_reward(by)
    assert R == pytest.approx(0.002, abs=1e-12)
    assert out["next", "info", "total"].item() == pytest.approx(R, abs=1e-7)
    expected = torch.tensor([R - team_reward(by - 1.0), R - team_reward(by + 1.0)], dtype=torch.float64)
    assert torch.allclose(reward, expected, rtol=1e-5, atol=1e-7), (reward, expected)
    assert reward[0] > 0.008 and reward[1] < -0.008  # credit to the one that pushed the right way
    assert env.physics.position[0].tolist() == pytest.approx([bx, by], abs=1e-9)  # the real box did not move


@pytest.mark.parametrize(
    ("task", "on_wall"), [("t", "end"), ("t_obstacles", "end"), ("t_moving_target", "end"), ("t", "continue")]
)
def test_each_counterfactual_world_steps_exactly_as_the_team_without_that_agent(task, on_wall):
    """For every agent i and 120 random steps (with wall, obstacle and target contacts and restarts; with
    ``on_wall=continue``, boxes that stay against a wall), the world in which i held back ends where a team
    of the other agents, loaded with the same state, ends: poses and contacts bit for bit; and
    D_i = R − R₋ᵢ to float32 rounding."""
    B, n = 8, 3
    env = BoxPushEnv(EnvConfig(n_agents=n, on_wall=on_wall), "difference", batch_size=B, seed=1, task=task)
    without = BoxPushEnv(EnvConfig(n_agents=n - 1, on_wall=on_wall), "full", batch_size=B, seed=1, task=task)
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    contacts = 0
    for _ in range(120):
        action = torch.randint(0, 6, (B, n), generator=gen)
        state = env.world_state()
        expected = []
        for i in range(n):
            without.load_world_state(state)
            tdw = without.observe()
            tdw.set(("agents", "action"), action[:, [j for j in range(n) if j != i]])
            r = without.step(tdw)["next", "info", "total"][:, 0]
            ph = without.physics
            expected.append((ph.position.copy(), ph.angle.copy(), ph.wall_contact.copy(), ph.target_contact.copy(), r))
        td.set(("agents", "action"), action)
        out, td = env.step_and_maybe_reset(td)
        team = out["next", "info", "total"][:, 0]
        for i, (pos, ang, wall, goal, r) in enumerate(expected):
            copy = env.counterfactuals.copies[i]
            assert np.array_equal(copy.position, pos) and np.array_equal(copy.angle, ang)
            assert np.array_equal(copy.wall_contact, wall) and np.array_equal(copy.target_contact, goal)
            d = out["next", "agents", "reward"][:, i, 0]
            assert torch.allclose(d, team - r, rtol=0, atol=2e-5 * max(1.0, team.abs().max().item()))
            contacts += int(wall.sum() + goal.sum())
    assert contacts >= 20  # the check covered steps with contacts


def test_shared_credit_gives_every_agent_the_team_reward_and_difference_changes_only_the_agents_rewards():
    B, n = 6, 4
    shared = BoxPushEnv(EnvConfig(n_agents=n), "full", batch_size=B, seed=3)
    diff = BoxPushEnv(EnvConfig(n_agents=n), "difference", batch_size=B, seed=3)
    td_s, td_d = shared.reset(), diff.reset()
    gen = torch.Generator().manual_seed(1)
    differed = False
    for _ in range(40):
        action = torch.randint(0, 6, (B, n), generator=gen)
        td_s.set(("agents", "action"), action)
        td_d.set(("agents", "action"), action.clone())
        out_s, td_s = shared.step_and_maybe_reset(td_s)
        out_d, td_d = diff.step_and_maybe_reset(td_d)
        r = out_s["next", "agents", "reward"]
        assert torch.equal(r, out_s["next", "info", "total"].view(B, 1, 1).expand(B, n, 1))
        assert (out_s["next", "info"] == out_d["next", "info"]).all()  # the team's terms, score and flags
        for key in (("agents", "observation"), "done"):  # and the same worlds
            assert torch.equal(out_s["next", key], out_d["next", key])
        differed |= not torch.equal(out_d["next", "agents", "reward"], r)
    assert differed


def test_potential_terms_follow_their_formula_with_zero_potential_after_a_terminal_step():
    gamma = 0.9
    reward = RewardConfig(
        distance=0.0, rotation=0.0, potential_distance=0.05, potential_orientation=7.0, shaping_gamma=gamma
    )
    env = BoxPushEnv(EnvConfig(n_agents=2), reward, batch_size=2, seed=0, task=STILL_T)
    td = env.reset()
    # world 1 just left of the target's face, moving into it: its step ends at the target (terminated)
    env.physics.set_pose(
        np.array([1]), np.array([[530.0, 400.0]]), np.array([math.pi / 2]), velocity=np.array([[30.0, 0.0]])
    )
    env._observe()
    d_old, q_old = env._now.dist.copy(), env._now.quality.copy()
    td = env.observe()
    td.set(("agents", "action"), torch.tensor([[3, 3], [1, 1]]))
    out = env.step(td)
    info = out["next", "info"]
    assert out["next", "terminated"][:, 0].tolist() == [False, True]
    d_new, q_new = env._now.dist, env._now.quality
    terminal = np.array([False, True])
    f_d = gamma * np.where(terminal, 0.0, -0.05 * d_new) + 0.05 * d_old
    f_q = gamma * np.where(terminal, 0.0, 7.0 * q_new) - 7.0 * q_old
    assert np.allclose(info["potential_distance"][:, 0].numpy(), f_d, rtol=1e-6)
    assert np.allclose(info["potential_orientation"][:, 0].numpy(), f_q, rtol=1e-6, atol=1e-6)
    total = sum(info[k][:, 0].double() for k in TERMS)
    assert torch.allclose(info["total"][:, 0].double(), total, atol=1e-4)
    assert set(POTENTIALS) <= set(TERMS)


def test_the_paper_reward_has_zero_shaping_terms():
    env = BoxPushEnv(EnvConfig(n_agents=2), "full", batch_size=3, seed=0)
    td = env.reset()
    td.set(("agents", "action"), torch.tensor([[0, 1], [2, 3], [4, 5]]))
    info = env.step(td)["next", "info"]
    for k in POTENTIALS:
        assert torch.equal(info[k], torch.zeros_like(info[k]))


def test_potential_shaping_leaves_the_optimal_policy_unchanged_on_a_small_mdp():
    """Ng et al. (1999): with F = γΦ(s') − Φ(s) and Φ = 0 after a terminal step, Q*_shaped = Q* − Φ(s), so the
    greedy policy is the same. A random MDP of 12 states (3 of them terminal), 4 actions, solved by value
    iteration; ``rewards.shaping`` is the function the env uses. Keeping Φ(s') at terminal steps instead (the
    mistake the terminal rule prevents) changes the optimal policy of this MDP."""
    rng = np.random.default_rng(0)
    S, A, gamma = 12, 4, 0.9
    terminal = np.zeros(S, dtype=bool)
    terminal[-3:] = True
    P = rng.dirichlet(np.ones(S) * 0.3, size=(S, A))  # P[s, a, s']
    R = rng.normal(size=(S, A, S))
    phi = rng.normal(scale=5.0, size=S)

    def solve(reward):
        q = np.zeros((S, A))
        for _ in range(2000):
            v = np.where(terminal, 0.0, q.max(1))
            q = (P * (reward + gamma * v[None, None, :])).sum(-1)
        return q

    F = shaping(phi[:, None, None], phi[None, None, :], np.broadcast_to(terminal, (S, A, S)), gamma)
    q, q_shaped = solve(R), solve(R + F)
    live = ~terminal
    assert np.allclose(q_shaped[live], q[live] - phi[live, None], atol=1e-9)
    assert np.array_equal(q_shaped[live].argmax(1), q[live].argmax(1))
    naive = gamma * phi[None, None, :] - phi[:, None, None]  # Φ(s') kept at terminal steps
    assert not np.array_equal(solve(R + naive)[live].argmax(1), q[live].argmax(1))


def test_difference_rewards_reach_the_memory_and_every_update_agrees_on_them():
    """The memory stores each agent's own reward; the native, fused and TorchRL-autograd updates then take the
    same steps (their TD targets use the agent's reward, not agent 0's)."""
    S, n = 2, 3
    results = {}
    for update in ("autograd", "fused", "native"):
        if update == "native":
            from boxpush.learners import native

            if native.unavailable_reason():
                continue
        torch.manual_seed(0)
        env = BoxPushEnv(EnvConfig(n_agents=n), "difference", batch_size=S, seed=0)
        learners = IQLearners(IQLConfig(update=update, learning_starts=10, batch_size=8, buffer_size=200), (S, n), 76)
        td = env.reset()
        rewards = []
        for _ in range(30):
            learners.act(td)
            out, td = env.step_and_maybe_reset(td)
            learners.observe(out)
            rewards.append(out["next", "agents", "reward"][..., 0])
            if learners.ready():
                learners.update()
        learners.complete_targets()
        stored = learners.memory.storage._storage["next", "reward"][:30]
        assert torch.equal(stored, torch.stack(rewards))
        assert not torch.equal(stored[..., 0], stored[..., 1])  # the agents' rewards differ
        results[update] = {k: v.detach().clone() for k, v in learners.qnet.params().items()}
    # 20 Adam steps from the same draws: float rounding moves parameters by ~1e-5 at most (measured 7e-6); an
    # update that read another agent's reward would move them by Adam-sized steps (lr = 1e-3 each)
    for update, params in results.items():
        for k, v in params.items():
            assert torch.allclose(v, results["autograd"][k], rtol=0, atol=3e-5), (update, k)


def small_config(reward: RewardConfig) -> RunConfig:
    return helpers.short_run_config(n_agents=3, max_steps=25, reward=reward, seeds=2, episodes=10, checkpoint_every=25)


@pytest.mark.parametrize("preset", ["difference", "potential"])
def test_a_run_with_a_new_reward_resumes_bit_for_bit_and_records_the_agents_spread(preset, tmp_path):
    cfg = small_config(reward_preset(preset))
    whole = tmp_path / "whole"
    Trainer(cfg, whole, log=lambda *_: None).run()
    broken = tmp_path / "broken"
    helpers.run_until_checkpoints(broken, 3, cfg)
    Trainer(cfg, broken, log=lambda *_: None).run()
    a, b = torch.load(whole / ckpt.FINAL, weights_only=True), torch.load(broken / ckpt.FINAL, weights_only=True)
    for k in a["params"]:
        assert torch.equal(a["params"][k], b["params"][k]), k
    records = (whole / "episodes.csv").read_text()
    assert records == (broken / "episodes.csv").read_text()

    rows = list(csv.DictReader(records.splitlines()))
    assert len(rows) == 20
    lo, hi, total = (np.array([float(r[c]) for r in rows]) for c in ("agent_return_min", "agent_return_max", "total"))
    assert (lo <= hi).all()
    if preset == "difference":
        assert (hi - lo).max() > 0  # the agents' own returns differ
        assert not np.allclose(lo, total)
    else:  # a shared reward: every agent's return is the team's
        assert np.allclose(lo, total, rtol=1e-5, atol=1e-4) and np.array_equal(lo, hi)
        assert any(float(r["potential_distance"]) != 0 for r in rows)
    assert a["reward"]["credit"] == cfg.reward.credit
    # the final networks' file rebuilds the env that trained them (the trajectory figure and videos do)
    from boxpush.analysis.episode import greedy_episode, replica_team

    env_cfg, task, reward, net, _, _ = replica_team(whole)
    assert reward == cfg.run_reward
    assert len(greedy_episode(env_cfg, task, reward, net)["actions"]) > 0


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"credit": "counterfactual"}, "reward.credit must be one of shared, difference, got 'counterfactual'"),
        ({"potential_distance": float("inf")}, "reward.potential_distance must be finite"),
        ({"goal": float("nan")}, "reward.goal must be finite"),
        ({"potential_orientation": -1.0}, "reward.potential_orientation must be >= 0"),
        ({"shaping_gamma": 1.5}, "reward.shaping_gamma must be in (0, 1]"),
    ],
)
def test_bad_reward_settings_are_refused_with_one_line(changes, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        RewardConfig(**changes)


def test_difference_credit_is_refused_for_joint_learners_and_a_foreign_shaping_gamma():
    base = small_config(reward_preset("difference"))
    with pytest.raises(ConfigError, match="reward.credit=difference gives each agent its own reward"):
        RunConfig(base.env, base.task, base.reward, VDNConfig(), base.train)
    shaped = RewardConfig(potential_distance=0.02, shaping_gamma=0.9)
    with pytest.raises(ConfigError, match=r"reward.shaping_gamma \(0.9\) differs from algo.gamma \(0.99\)"):
        RunConfig(base.env, base.task, shaped, IQLConfig(), base.train)
    with pytest.raises(ConfigError, match=r"reward.shaping_gamma \(0.9\) differs"):  # unshaped: not silently unused
        RunConfig(base.env, base.task, RewardConfig(shaping_gamma=0.9), IQLConfig(), base.train)
    with pytest.raises(ValueError, match="a shaped reward needs reward.shaping_gamma"):
        BoxPushEnv(reward=RewardConfig(potential_distance=0.02))
    assert (
        RunConfig(
            base.env, base.task, RewardConfig(potential_distance=0.02), IQLConfig(), base.train
        ).run_reward.shaping_gamma
        == 0.99
    )


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("reward.credit=individual", "reward.credit must be one of shared, difference"),
        ("reward.potential_orientation=inf", "reward.potential_orientation"),
        ("algo=qmix", "reward.credit=difference gives each agent its own reward"),
    ],
)
def test_train_py_refuses_bad_reward_input_with_one_line_and_exit_2(override, fragment, tmp_path):
    proc = helpers.run_script(
        "train.py", "reward=difference", override, f"hydra.run.dir={tmp_path / 'run'}", timeout=120
    )
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "[torchrl]" not in line]
    assert proc.returncode == 2, (proc.stdout[-1000:], proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("boxpush: error: ") and fragment in lines[0], proc.stderr[-2000:]


def test_new_reward_designs_sweep_and_evaluate_from_the_command_line(tmp_path):
    """``train.py -m reward=difference,potential,goal_only`` trains each; evaluate.py tests a design's
    networks and refuses a pool that mixes designs; the study's report reads the sweep."""
    sweep = tmp_path / "sweep"
    proc = helpers.run_script(
        "train.py",
        "-m",
        "hydra/launcher=local",
        "reward=difference,potential,goal_only",
        "env.n_agents=2",
        *helpers.TINY_SWEEP,
        f"hydra.sweep.dir={sweep}",
        "hydra.sweep.subdir=${hydra:runtime.choices.reward}",
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    rows = json.loads((sweep / "summary.json").read_text())["jobs"]
    assert sorted((r["reward"], r["status"]) for r in rows) == [
        ("difference", "finished"),
        ("goal_only", "finished"),
        ("potential", "finished"),
    ]
    result = json.loads((sweep / "difference" / "result.json").read_text())
    assert result["reward_credit"] == "difference"
    out = helpers.run_script(
        "evaluate.py",
        f"sources=[{sweep / 'difference'}]",
        "test_sizes=[1,2]",
        "episodes=4",
        f"output_dir={tmp_path / 'm'}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((tmp_path / "m" / "transfer.json").read_text())["mean"]
    report = tmp_path / "report"
    out = helpers.run_script(
        "-m", "boxpush.studies.rewards", str(sweep), "--out", str(report), "--transfer-size", "0", "--pivotal", "3"
    )
    assert out.returncode == 0, out.stderr[-3000:]
    study = list(csv.DictReader((report / "study.csv").read_text().splitlines()))
    assert sorted((r["reward"], r["replicas"]) for r in study) == [
        ("difference", "2"),
        ("goal_only", "2"),
        ("potential", "2"),
    ]
    assert (report / "study.png").exists() and (report / "leaders.csv").exists()
    (pivotal,) = csv.DictReader((report / "pivotal.csv").read_text().splitlines())
    assert int(pivotal["wall_contacts"]) > 0 and 0 <= float(pivotal["wall_also_without_agent"]) <= 1
    mixed = helpers.run_script(
        "evaluate.py", f"sources=[{sweep}]", "test_sizes=[2]", "episodes=4", f"output_dir={tmp_path / 'x'}"
    )
    # potential (C_r = 0) beside difference (C_r = 0.1): refused with one line, before anything is evaluated
    assert mixed.returncode == 2 and "the sources mix runs trained with different" in mixed.stderr, mixed.stderr[-2000:]
    assert len(mixed.stderr.strip().splitlines()) == 1


def test_the_study_verdicts_follow_the_pre_stated_rule():
    from boxpush.studies.rewards import MARGIN, verdict

    assert MARGIN == 10.0
    assert verdict(0.5, 20.0) == "better" and verdict(-20.0, -0.5) == "worse"
    assert verdict(-9.0, 9.5) == "equivalent"  # inside ±10
    assert verdict(-12.0, 3.0) == "inconclusive" and verdict(-3.0, 10.0) == "inconclusive"
