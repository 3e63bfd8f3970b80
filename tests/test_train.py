"""train.py end to end: bad input fails at start-up, a killed run resumes exactly, a tiny run learns."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import helpers
import pytest
import torch

from boxpush.learners import native

ROOT = helpers.ROOT
TINY = [
    "env.n_agents=2",
    "train.n_seeds=2",
    "train.episodes=40",
    "algo.eps_steps=600",
    "train.eval_every_steps=0",
    "train.final_eval_episodes=2",
    "train.log_every_steps=100",
    "train.progress=false",
]


train = helpers.train


@pytest.fixture(scope="module")
def five_episodes(tmp_path_factory):
    """One finished tiny run (TINY for 5 episodes, the default seed and update), trained once for the tests
    that need a finished run to resume, refuse or repeat: each copies it into its own folder."""
    run = tmp_path_factory.mktemp("five_episodes") / "run"
    train(*TINY, "train.episodes=5", f"hydra.run.dir={run}")
    return run


def copy_of(run, tmp_path, name: str = "run"):
    shutil.copytree(run, tmp_path / name)
    return tmp_path / name


@pytest.mark.parametrize(
    "override, message",
    [
        ("env.n_agnts=3", "n_agnts"),  # misspelt key: Hydra's own message
        ("algo.batch_size=5000", "algo.batch_size (5000) must not exceed algo.buffer_size"),  # ours
    ],
)
def test_bad_input_fails_at_start_up_with_a_clear_message(override, message, tmp_path):
    proc = train(override, f"hydra.run.dir={tmp_path / 'run'}", check=False, timeout=120)
    assert proc.returncode != 0
    err = proc.stderr
    assert message in err, err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


@pytest.mark.parametrize(
    "override, message",
    [
        ("train.n_seeds=0", "train.n_seeds must be >= 1"),
        ("algo.eps_init=1.5", "algo.eps_init must be in [0, 1]"),
        ("env.substeps=abc", "substeps"),  # wrong type
        ("reward=nonexistent", "nonexistent"),  # unknown preset
        ("task.box.size=[60,-1]", "task.box.size must be positive"),
    ],
)
def test_bad_values_are_refused_when_the_config_is_built(override, message):
    from hydra import compose, initialize_config_dir

    from boxpush.config import register, to_run_config
    from boxpush.errors import ConfigError

    register()
    with pytest.raises(Exception, match=re.escape(message)) as info:
        with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
            to_run_config(compose("config", overrides=[override, "name=x"]))
    assert (
        isinstance(info.value, ConfigError)
        or "hydra" in type(info.value).__module__
        or "omegaconf" in type(info.value).__module__
    )


def test_killed_run_resumes_to_identical_parameters_and_records(tmp_path):
    """SIGKILL at three moments, one of them half way through writing a checkpoint, then resume each time."""
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    # long enough that each kill lands before the run ends: the last one comes at most 2 checkpoints and
    # 1.5 s after the start of its attempt, about 1,800 steps on a machine running 1,000 steps/s (90
    # episodes are about 3,500 steps)
    args = [*TINY, "train.episodes=90", "train.checkpoint_every_steps=150"]
    train(*args, f"hydra.run.dir={whole}")
    total_steps = json.loads((whole / "result.json").read_text())["env_steps"]
    assert total_steps > 2500

    cmd = [sys.executable, "train.py", *args, f"hydra.run.dir={broken}"]
    for attempt, (fault, delay) in enumerate([("", 0.7), ("kill-in-save:2", None), ("", 1.5)]):
        env = {**os.environ, "BOXPUSH_FAULT": fault}
        before = (broken / "checkpoint.pt").stat().st_mtime_ns if (broken / "checkpoint.pt").exists() else None
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        deadline = time.time() + 240
        if delay is None:  # the fault kills it inside its second checkpoint write
            proc.wait(timeout=240)
            assert proc.returncode == -signal.SIGKILL
            assert list(broken.glob(".checkpoint.pt.tmp-*")), "the interrupted write left its temporary file"
            continue
        while not (broken / "checkpoint.pt").exists() or (broken / "checkpoint.pt").stat().st_mtime_ns == before:
            assert proc.poll() is None and time.time() < deadline, f"attempt {attempt}: ended before a new checkpoint"
            time.sleep(0.02)
        time.sleep(delay)  # die between checkpoints, with episodes recorded after the last one
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not (broken / "final_networks.pt").exists()

    out = train(*args, f"hydra.run.dir={broken}")
    assert "resumed from" in out.stdout
    helpers.assert_same_run(whole, broken)  # no episode lost or recorded twice


@pytest.mark.skipif(bool(native.unavailable_reason()), reason="the native kernel does not build here")
def test_auto_records_the_update_it_picks_and_a_run_goes_on_with_the_one_it_began_with(five_episodes, tmp_path):
    update_of = lambda run: json.loads((run / "run.json").read_text())["config"]["algo"]["update"]
    new, old = copy_of(five_episodes, tmp_path, "new"), tmp_path / "old"  # new: the default, algo.update=auto
    choice = json.loads((new / "run.json").read_text())["update_choice"]  # the faster here, timed or cached
    assert update_of(new) == choice["auto"] in ("native", "fused")
    assert re.search(
        r"(timed now|cached) on .*: native \(\w+ build\) [\d.]+ ms against fused [\d.]+ ms", choice["why"]
    ), choice
    assert train(*TINY, "train.episodes=5", f"hydra.run.dir={new}")  # finished: the run and its reason stand
    assert json.loads((new / "run.json").read_text())["update_choice"] == choice
    first = train(*TINY, "train.episodes=5", "algo.update=fused", f"hydra.run.dir={old}")
    again = train(*TINY, "train.episodes=5", f"hydra.run.dir={old}")  # auto now: the finished fused run stands
    assert update_of(old) == "fused" and "update: fused" in first.stdout
    assert "already finished" in again.stdout and update_of(old) == "fused"  # not refused as another configuration


def test_resume_refuses_a_changed_configuration(five_episodes, tmp_path):
    run = copy_of(five_episodes, tmp_path)
    proc = train(*TINY, "train.episodes=5", "algo.lr=0.01", f"hydra.run.dir={run}", check=False)
    assert proc.returncode != 0 and "another configuration" in proc.stderr and "algo.lr" in proc.stderr


@pytest.mark.slow
def test_tiny_training_run_beats_a_random_team(tmp_path):
    """Four replicas of a 4-agent team, 300 episodes each: about 1.5 minutes on one core.

    DQN with a 1000-transition memory varies a lot by replica (one of these scored 6, another 63), so the
    test asserts the mean of four. Measured with this budget: seed 0 → 40.7, seed 1 → 22.9, seed 2 → 31.6
    (Intel, AVX-512), seed 0 → 22.5 (AMD EPYC, AVX2); the bar is three times the random team's score (at
    least 15), measured over 1,000 episodes from its own generator: 6.3 ± 0.6. (It drew from the global RNG
    over 80 episodes, so its value depended on the tests run before it in the same process: 9.7 once.)
    """
    from boxpush.env import BoxPushEnv, EnvConfig
    from boxpush.env.episodes import run_episodes

    run = tmp_path / "run"
    t0 = time.time()
    train(
        "env.n_agents=4",
        "train.n_seeds=4",
        "train.episodes=300",
        "algo.eps_steps=4000",
        "train.eval_every_steps=0",
        "train.final_eval_episodes=20",
        "train.progress=false",
        "seed=0",
        f"hydra.run.dir={run}",
        timeout=400,
    )
    seconds = time.time() - t0
    result = json.loads((run / "result.json").read_text())
    env = BoxPushEnv(EnvConfig(n_agents=4), batch_size=100, seed=5)
    gen = torch.Generator().manual_seed(5)
    random_team = lambda td: torch.randint(0, 6, (100, 4), generator=gen)
    random = run_episodes(env, random_team, episodes_per_world=10)["score"].mean().item()
    print(
        f"trained greedy score {result['final_score_mean']:.1f} (replicas {result['final_scores']}) "
        f"vs random team {random:.1f}, {seconds:.0f} s"
    )  # the time is printed, not asserted: benchmarks measure speed
    assert result["final_score_mean"] > max(3 * random, 15)


def test_non_finite_loss_stops_the_run_naming_step_and_replica(tmp_path):
    from boxpush.config import RunConfig, TrainConfig
    from boxpush.env import EnvConfig, RewardConfig, task_preset
    from boxpush.learners.iql import NumericalError
    from boxpush.learners.schema import IQLConfig
    from boxpush.training.trainer import Trainer

    cfg = RunConfig(
        EnvConfig(n_agents=2),
        task_preset("t"),
        RewardConfig(),
        IQLConfig(eps_steps=100),
        TrainConfig(n_seeds=3, episodes=50, eval_every_steps=0, checkpoint_every_steps=40, progress=False),
    )
    trainer = Trainer(cfg, tmp_path / "run", log=lambda *_: None)
    real_update = trainer.learners.update

    def update():
        loss = real_update()
        if trainer.step >= 45:
            loss[1, 0] = float("nan")
        return loss

    trainer.learners.update = update
    with pytest.raises(NumericalError, match=r"env step 45 in replica 1, agent 0"):
        trainer.run()
    assert (tmp_path / "run" / "checkpoint.pt").exists()  # the checkpoint of step 40 is kept


def test_a_finished_run_is_detected_and_not_redone(five_episodes, tmp_path):
    run = copy_of(five_episodes, tmp_path)
    before = (run / "final_networks.pt").stat().st_mtime_ns
    out = train(*TINY, "train.episodes=5", f"hydra.run.dir={run}")
    assert "already finished" in out.stdout
    assert (run / "final_networks.pt").stat().st_mtime_ns == before


def test_corrupted_checkpoint_is_named_and_the_previous_one_used(tmp_path):
    from boxpush.training import checkpoint as ckpt

    ckpt.save_checkpoint({"step": 1}, tmp_path)
    ckpt.save_checkpoint({"step": 2}, tmp_path)
    data = (tmp_path / ckpt.CHECKPOINT).read_bytes()
    (tmp_path / ckpt.CHECKPOINT).write_bytes(data[: len(data) // 2])  # truncated, as by a full disk
    warnings = []
    assert ckpt.load_checkpoint(tmp_path, warn=warnings.append) == {"step": 1}
    assert str(tmp_path / ckpt.CHECKPOINT) in warnings[0] and "unreadable" in warnings[0]
    (tmp_path / ckpt.PREVIOUS).write_bytes(b"garbage")
    with pytest.raises(ckpt.CheckpointError, match="no usable checkpoint"):
        ckpt.load_checkpoint(tmp_path, warn=warnings.append)


def test_same_seed_is_bit_identical_and_another_seed_differs(five_episodes, tmp_path):
    runs = {"a": helpers.run_outcome(five_episodes)}  # the default seed, 0
    for name, seed in (("b", 0), ("c", 1)):
        # b in a fresh interpreter: a and c are forked from one server, with its hash seed (tests/script_server.py)
        fresh = {"BOXPUSH_TESTS_FORK": "0"} if name == "b" else None
        train(*TINY, "train.episodes=5", f"seed={seed}", f"hydra.run.dir={tmp_path / name}", env=fresh)
        runs[name] = helpers.run_outcome(tmp_path / name)
    (pa, ra), (pb, rb), (pc, rc) = runs["a"], runs["b"], runs["c"]
    assert all(torch.equal(pa[k], pb[k]) for k in pa) and ra == rb
    assert not all(torch.equal(pa[k], pc[k]) for k in pa) and ra != rc
