"""Property tests: random teams, action sequences and start jitters never break the world."""

import math

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from boxpush.env import BoxPushEnv, task_preset
from boxpush.env.geometry import box_corners

TARGET_HALF = np.array([30.0, 105.0])
TARGET_CENTRE = np.array([600.0, 400.0])


def inside_target(points: np.ndarray, slack: float) -> bool:
    local = np.abs(points - TARGET_CENTRE)
    return bool(((local[:, 0] < TARGET_HALF[0] - slack) & (local[:, 1] < TARGET_HALF[1] - slack)).any())


# A step's team action: everyone pushes the same region (the fastest way to build up speed) or all differ.
team_step = st.one_of(
    st.integers(0, 5).map(lambda a: ("same", a)), st.integers(0, 2**31 - 1).map(lambda s: ("random", s))
)


@settings(
    max_examples=200,
    deadline=None,
    derandomize=True,  # the same examples in every CI run
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    n=st.integers(1, 10),
    jitter=st.tuples(st.floats(0, 40), st.floats(0, 45)),
    on_wall=st.sampled_from(["end", "continue"]),
    plan=st.lists(team_step, min_size=1, max_size=40),
    repeat=st.integers(1, 6),
    seed=st.integers(0, 1000),
)
def test_random_play_keeps_the_world_sound(n, jitter, on_wall, plan, repeat, seed):
    cap = 60
    task = task_preset("t").updated({"start.jitter_px": jitter[0], "start.jitter_deg": jitter[1]})
    env = BoxPushEnv(n_agents=n, on_wall=on_wall, max_steps=cap, seed=seed, task=task)
    td = env.reset()
    steps_in_episode = 0
    for kind, value in [p for p in plan for _ in range(repeat)]:
        if kind == "same":
            actions = torch.full((1, n), value, dtype=torch.int64)
        else:
            actions = torch.randint(0, 6, (1, n), generator=torch.Generator().manual_seed(value))
        td.set(("agents", "action"), actions)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        steps_in_episode += 1
        obs = nxt["agents", "observation"]
        assert torch.isfinite(obs).all() and torch.isfinite(nxt["agents", "reward"]).all()
        pos, ang = env.physics.position[0], env.physics.angle[0]
        assert np.isfinite(pos).all() and math.isfinite(ang)
        corners = box_corners(torch.tensor(pos), torch.tensor(ang), 60, 150).numpy()
        # never through a wall: a spinning box jammed into a corner of the arena may sink a corner some px into
        # a wall (pymunk resolves contacts with penetration; 9 px seen), but its centre stays in the arena and
        # no corner gets anywhere near the far side of the wall
        assert (corners > -15.0).all() and (corners < 815.0).all(), corners
        assert (pos > 15).all() and (pos < 785).all(), pos
        assert not inside_target(corners, slack=2.0)  # never into the target
        t_corners = box_corners(torch.tensor(TARGET_CENTRE), torch.tensor(0.0, dtype=torch.float64), 60, 210).numpy()
        rel = t_corners - pos
        c, s = math.cos(-ang), math.sin(-ang)
        local = np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], 1)
        assert not ((np.abs(local[:, 0]) < 28) & (np.abs(local[:, 1]) < 73)).any()
        speed = float(np.hypot(*env.physics.velocity[0]))
        assert speed < 10 * (1 + cap)  # bounded by n pushes of 1 px/s per step
        if bool(nxt["done"]):
            assert steps_in_episode <= cap
            if bool(nxt["truncated"]):
                assert steps_in_episode == cap
            steps_in_episode = 0
        assert steps_in_episode < cap


def test_largest_reachable_speed_does_not_tunnel_through_a_wall():
    """Ten agents push one way for as long as the arena allows, with wall contacts not ending the episode."""
    task = task_preset("t").updated({"start.position": [400.0, 100.0]})
    env = BoxPushEnv(n_agents=10, on_wall="continue", max_steps=150, task=task)
    env.reset()
    td = TensorDict({("agents", "action"): torch.full((1, 10), 3)}, batch_size=[1])  # region 4 pushes +y
    top = 0.0
    for _ in range(40):
        nxt = env.step(td)["next"]
        top = max(top, float(np.hypot(*env.physics.velocity[0])))
        corners = box_corners(torch.tensor(env.physics.position[0]), torch.tensor(env.physics.angle[0]), 60, 150)
        assert float(corners[:, 1].max()) < 800.5
    assert top >= 100  # ~100 px/s, the most a run across the arena builds up: 10 px per substep
    assert bool(nxt["info", "wall"])
