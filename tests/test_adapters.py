"""The PettingZoo and Gymnasium adapters: their libraries' own API tests, and step-for-step equality with BoxPushEnv."""

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test, seed_test

from boxpush.adapters.gymnasium_env import ENV_ID, BoxPushGymEnv
from boxpush.adapters.pettingzoo_env import env as aec_env
from boxpush.adapters.pettingzoo_env import parallel_env
from boxpush.env import BoxPushEnv, ConfigError
from boxpush.env.boxpush_env import INFO_FLAGS, INFO_KEYS, INFO_MOTION
from boxpush.env.schema import reward_preset
from boxpush.env.scripted import ScriptedTeam

# jitter on, so that seeds matter and a wrong seeding shows up as different starts
JITTER = dict(task="t")  # the T's starts: ±20 px, ±10°
# long episodes: walls only penalise, so episodes run to max_steps and end by truncation
LONG = dict(JITTER, on_wall="continue", max_steps=60)


def no_warnings(run):
    """Run ``run()`` and fail on any warning: PettingZoo's and Gymnasium's checkers report many problems
    as warnings, not errors (a live agent without an observation, a reused array, ...)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", category=FutureWarning)
        run()
    assert not caught, [str(w.message) for w in caught]


# ---------------------------------------------------------------- PettingZoo's own tests
@pytest.mark.parametrize("n", [1, 4, 10])
@pytest.mark.parametrize("world", [JITTER, LONG], ids=["wall_ends", "truncates"])
def test_parallel_api_test(n, world):
    no_warnings(lambda: parallel_api_test(parallel_env(n_agents=n, **world), num_cycles=1000))


@pytest.mark.parametrize("n", [1, 4, 10])
@pytest.mark.parametrize("world", [JITTER, LONG], ids=["wall_ends", "truncates"])
def test_parallel_seed_test(n, world):
    no_warnings(lambda: parallel_seed_test(lambda: parallel_env(n_agents=n, **world)))


def aec_for_render_test(n):
    # render_test first builds the env with render_mode="human" only to read metadata["render_modes"], then
    # tests each listed mode; there is no "human" mode (no window), so that probe gets an env without one.
    return lambda render_mode=None: aec_env(
        n_agents=n, render_mode=None if render_mode == "human" else render_mode, **LONG
    )


@pytest.mark.parametrize("n", [1, 4, 10])
def test_render_test(n):
    no_warnings(lambda: render_test(aec_for_render_test(n)))


@pytest.mark.parametrize("n", [1, 4, 10])
def test_aec_form_passes_api_and_seed_tests(n):
    no_warnings(lambda: api_test(aec_env(n_agents=n, **LONG), num_cycles=200))
    no_warnings(lambda: seed_test(lambda: aec_env(n_agents=n, **LONG)))


# ---------------------------------------------------------------- Gymnasium's own checker
def test_gymnasium_check_env_on_the_registered_env():
    env = gymnasium.make(ENV_ID, render_mode="rgb_array", **JITTER)
    assert env.spec.max_episode_steps is None  # the world truncates itself: no TimeLimit on top
    # on the unwrapped env (as check_env asks), which keeps the spec: the reset-determinism checks need it
    no_warnings(lambda: check_env(env.unwrapped))
    no_warnings(lambda: check_env(gymnasium.make(ENV_ID, **LONG).unwrapped))  # episodes that truncate


def test_gymnasium_make_by_module_path_and_a_vector_env():
    env = gymnasium.make("boxpush.adapters.gymnasium_env:" + ENV_ID, max_steps=5)
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and info == {}
    vec = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", **LONG)
    obs, _ = vec.reset(seed=[1, 2])
    assert obs.shape == (2, 76) and not np.array_equal(obs[0], obs[1])  # seeds 1 and 2: different starts
    for _ in range(3):
        obs, reward, terminated, truncated, info = vec.step(vec.action_space.sample())
    assert reward.shape == (2,) and set(info) >= set(INFO_KEYS)


# ---------------------------------------------------------------- equal to the TorchRL env, step for step
def random_policy(env, gen):
    return lambda: torch.randint(0, 6, (1, env.n_agents), generator=gen)


def scripted_policy(env, gen):
    team = ScriptedTeam(env)
    return lambda: team()


@pytest.mark.parametrize(
    "world,policy,ends",
    [(JITTER, random_policy, "wall"), (JITTER, scripted_policy, "success"), (LONG, random_policy, "truncated")],
    ids=["random_wall_ends", "scripted_reaches_target", "random_truncates"],
)
def test_parallel_env_equals_torchrl_env_for_200_steps(world, policy, ends):
    n, seed = 4, 11
    ref = BoxPushEnv(batch_size=1, n_agents=n, seed=seed, **world)
    pz = parallel_env(n_agents=n, **world)
    act = policy(ref, torch.Generator().manual_seed(5))
    td = ref.reset()
    obs, _ = pz.reset(seed=seed)
    seen = {"wall": 0, "success": 0, "truncated": 0, "episodes": 0}
    if ends == "success":
        team = ScriptedTeam(ref)
    for _ in range(200):
        for i, agent in enumerate(pz.possible_agents):  # the state acted on, also after each reset
            np.testing.assert_array_equal(obs[agent], td["agents", "observation"][0, i].numpy())
        actions = act()
        td["agents", "action"] = actions
        out, td = ref.step_and_maybe_reset(td)
        nxt = out["next"]
        obs, rewards, terminations, truncations, infos = pz.step(
            {agent: int(actions[0, i]) for i, agent in enumerate(pz.possible_agents)}
        )
        for i, agent in enumerate(pz.possible_agents):
            np.testing.assert_array_equal(obs[agent], nxt["agents", "observation"][0, i].numpy())
            assert rewards[agent] == float(nxt["agents", "reward"][0, i, 0])
            assert terminations[agent] == bool(nxt["terminated"]) and truncations[agent] == bool(nxt["truncated"])
            assert infos[agent] == {k: v.item() for k, v in nxt["info"].items()}
        if bool(nxt["done"]):
            assert pz.agents == []
            seen["episodes"] += 1
            seen["truncated"] += bool(nxt["truncated"])
            seen["wall"] += infos["agent_0"]["wall"]
            seen["success"] += infos["agent_0"]["success"]
            if ends == "success":
                team.episode_done(torch.ones(1, dtype=torch.bool))
            obs, _ = pz.reset()
    assert seen["episodes"] >= 2 and seen[ends] >= 1, seen  # resets and the intended kind of episode end were met


@pytest.mark.parametrize("reward", ["difference", "potential"])
def test_per_agent_and_shaped_rewards_reach_each_agent_as_the_torchrl_env_gives_them(reward):
    # potential shaping needs the learner's discount (the invariance holds only under it): here the paper's
    design = reward_preset(reward).with_gamma(0.99) if reward == "potential" else reward
    n, seed = 4, 3
    ref = BoxPushEnv(batch_size=1, n_agents=n, seed=seed, reward=design, **JITTER)
    pz = parallel_env(n_agents=n, reward=design, **JITTER)
    act = random_policy(ref, torch.Generator().manual_seed(2))
    td = ref.reset()
    pz.reset(seed=seed)
    spread = 0.0
    for _ in range(80):
        actions = act()
        td["agents", "action"] = actions
        out, td = ref.step_and_maybe_reset(td)
        _, rewards, _, _, infos = pz.step({agent: int(actions[0, i]) for i, agent in enumerate(pz.possible_agents)})
        mine = [rewards[agent] for agent in pz.possible_agents]
        assert mine == out["next", "agents", "reward"][0, :, 0].tolist()
        spread = max(spread, max(mine) - min(mine))
        if bool(out["next", "done"]):
            pz.reset()
    # difference rewards differ between agents; shaping gives every agent the team reward
    assert (spread > 0) == (reward == "difference"), spread


def test_gymnasium_env_equals_torchrl_env_for_200_steps():
    ref = BoxPushEnv(batch_size=1, n_agents=1, seed=4, **JITTER)
    env = BoxPushGymEnv(**JITTER)
    gen = torch.Generator().manual_seed(9)
    td = ref.reset()
    obs, _ = env.reset(seed=4)
    episodes = 0
    for _ in range(200):
        np.testing.assert_array_equal(obs, td["agents", "observation"][0, 0].numpy())
        a = torch.randint(0, 6, (1, 1), generator=gen)
        td["agents", "action"] = a
        out, td = ref.step_and_maybe_reset(td)
        nxt = out["next"]
        obs, reward, terminated, truncated, info = env.step(int(a))
        np.testing.assert_array_equal(obs, nxt["agents", "observation"][0, 0].numpy())
        assert reward == float(nxt["agents", "reward"][0, 0, 0]) and info == {
            k: v.item() for k, v in nxt["info"].items()
        }
        assert (terminated, truncated) == (bool(nxt["terminated"]), bool(nxt["truncated"]))
        if terminated or truncated:
            episodes += 1
            obs, _ = env.reset()
    assert episodes >= 2


# ---------------------------------------------------------------- the contract around the tests
def test_spaces_follow_the_env_specs():
    pz = parallel_env(n_agents=3, n_sectors=12, obs_scalars=["alpha", "omega", "v"])
    spec = pz.world.observation_spec["agents", "observation"]
    for agent in pz.possible_agents:
        space = pz.observation_space(agent)
        assert space.shape == (3 * 12 + 3,) == tuple(spec.shape[2:]) and space.dtype == np.float32
        assert pz.action_space(agent) == gymnasium.spaces.Discrete(pz.world.action_spec["agents", "action"].space.n)
    gym_env = BoxPushGymEnv(obs_scalars=["alpha", "beta", "v"])
    assert gym_env.observation_space.shape == (75,) and gym_env.action_space == gymnasium.spaces.Discrete(6)


def test_episode_end_removes_every_agent_and_infos_carry_every_term():
    pz = parallel_env(n_agents=2, max_steps=3, on_wall="continue")
    obs, infos = pz.reset(seed=0)
    assert infos == {"agent_0": {}, "agent_1": {}}
    for t in range(3):
        obs, rewards, terminations, truncations, infos = pz.step({"agent_0": 0, "agent_1": 1})
        assert set(infos["agent_0"]) == set(INFO_KEYS) | set(INFO_FLAGS) | set(INFO_MOTION)
        assert rewards["agent_0"] == rewards["agent_1"] == infos["agent_0"]["total"]
        assert truncations["agent_0"] is (t == 2) and terminations["agent_0"] is False
    assert pz.agents == []
    np.testing.assert_array_equal(pz.state(), obs["agent_1"])
    with pytest.raises(RuntimeError, match="reset"):
        pz.step({})


def test_bad_input_is_refused_with_a_message():
    pz = parallel_env(n_agents=2)
    pz.reset(seed=0)
    with pytest.raises(ValueError, match="missing \\['agent_1'\\]"):
        pz.step({"agent_0": 1})
    with pytest.raises(ValueError, match="unknown \\['agent_7'\\]"):
        pz.step({"agent_0": 1, "agent_1": 1, "agent_7": 0})
    with pytest.raises(ValueError, match="0..5"):  # BoxPushEnv's own check
        pz.step({"agent_0": 6, "agent_1": 0})
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="human")
    with pytest.raises(TypeError, match="BoxPushEnv"):
        parallel_env(batch_size=8)
    with pytest.raises(ConfigError, match="n_agents"):
        parallel_env(n_agents=0)
    with pytest.raises(ValueError, match="pettingzoo"):
        BoxPushGymEnv(n_agents=3)


def test_reset_with_a_seed_after_an_ended_episode_starts_like_a_fresh_env():
    # the step that ends an episode draws the next start from the old stream; reset(seed=) must not use it
    pz = parallel_env(n_agents=1, max_steps=2, **JITTER)
    pz.reset(seed=1)
    for _ in range(2):
        pz.step({"agent_0": 0})
    obs, _ = pz.reset(seed=7)
    fresh, _ = parallel_env(n_agents=1, max_steps=2, **JITTER).reset(seed=7)
    np.testing.assert_array_equal(obs["agent_0"], fresh["agent_0"])
    other, _ = parallel_env(n_agents=1, **JITTER).reset(seed=8)
    assert not np.array_equal(other["agent_0"], fresh["agent_0"])


def test_render_is_the_env_renderer_with_the_last_pushes_drawn():
    pz = parallel_env(n_agents=3, render_mode="rgb_array", render_size=200)
    pz.reset(seed=0)
    before = pz.render()
    np.testing.assert_array_equal(before, pz.world.render(0, size=200))
    pz.step({"agent_0": 0, "agent_1": 2, "agent_2": 2})
    frame = pz.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(frame, pz.world.render(0, actions=np.array([0, 2, 2]), size=200))
    assert not np.array_equal(frame, pz.world.render(0, size=200))  # the agents are drawn
    with pytest.warns(UserWarning, match="render_mode"):
        assert parallel_env(n_agents=1).render() is None  # no render_mode: nothing, and a warning saying why
