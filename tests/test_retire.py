"""Retiring finished replicas: the batch shrinks, every replica still gets exactly its episodes, and a run
killed after a retirement resumes to the identical result."""

import csv
import json

import helpers
import numpy as np
import pytest
import torch

from boxpush.config import RunConfig, TrainConfig
from boxpush.env import BoxPushEnv, EnvConfig, RewardConfig, task_preset
from boxpush.learners.iql import IQLearners
from boxpush.learners.schema import IQLConfig
from boxpush.training.trainer import Trainer


def config(retire: bool, checkpoint_every: int = 0) -> RunConfig:
    # starts near the left wall and short episodes: about a third end on the wall at uneven lengths, so
    # the replicas finish their episodes at different steps
    env = EnvConfig(n_agents=2, max_steps=20)
    return RunConfig(
        env,
        task_preset("t").updated({"start.position": [110.0, 400.0]}),
        RewardConfig(),
        IQLConfig(eps_steps=200, target_update_steps=20),
        TrainConfig(
            n_seeds=4,
            episodes=25,
            eval_every_steps=0,
            final_eval_episodes=2,
            log_every_steps=50,
            checkpoint_every_steps=checkpoint_every,
            progress=False,
            retire_finished=retire,
        ),
    )


def episodes_by_replica(run_dir):
    with open(run_dir / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for r in rows:
        out.setdefault(int(r["replica"]), []).append(r)
    return out


def test_finished_replicas_leave_the_batch_and_each_gets_its_episodes(tmp_path):
    trainer = Trainer(config(retire=True), tmp_path / "run", log=lambda *_: None)
    sizes = []
    real = trainer._retire_finished

    def retire():
        td = real()
        sizes.append((trainer.step, len(trainer.live), trainer.env.batch_size[0], trainer.learners.group_shape))
        return td

    trainer._retire_finished = retire
    result = trainer.run()
    assert sizes, "no replica retired before the last one finished"
    for _, live, worlds, group in sizes:
        assert live == worlds == group[0] < 4 and group[1] == 2
    assert [s[1] for s in sizes] == sorted((s[1] for s in sizes), reverse=True)
    by_replica = episodes_by_replica(tmp_path / "run")
    assert sorted(by_replica) == [0, 1, 2, 3]
    final_networks = torch.load(tmp_path / "run" / "final_networks.pt", weights_only=False)
    for r, rows in by_replica.items():
        assert [int(x["episode"]) for x in rows] == list(range(1, 26))
        assert int(final_networks["env_steps"][r]) == int(rows[-1]["step"])  # snapshot at its last episode
    # the work done counts only the replicas still training: less than 4 worlds for every step
    assert result["replica_steps_this_session"] < 4 * result["env_steps"]
    assert result["replica_steps_this_session"] == int(final_networks["env_steps"].sum())


def test_lockstep_without_retiring_steps_every_replica_to_the_end(tmp_path):
    result = Trainer(config(retire=False), tmp_path / "run", log=lambda *_: None).run()
    assert result["replica_steps_this_session"] == 4 * result["env_steps"]
    assert all(len(v) == 25 for v in episodes_by_replica(tmp_path / "run").values())


class Killed(Exception):
    pass


def test_a_run_killed_after_a_retirement_resumes_to_identical_results(tmp_path):
    whole = tmp_path / "whole"
    Trainer(config(retire=True, checkpoint_every=10), whole, log=lambda *_: None).run()

    broken = tmp_path / "broken"
    trainer = Trainer(config(retire=True, checkpoint_every=10), broken, log=lambda *_: None)
    real_save = trainer.save
    seen = []

    def save_then_die():
        real_save()
        if len(trainer.live) < 4:  # the checkpoint holds a smaller group: die a few steps after it
            seen.append(len(trainer.live))
            trainer.save = lambda: (_ for _ in ()).throw(Killed())

    trainer.save = save_then_die
    with pytest.raises(Killed):
        trainer.run()
    assert seen and not (broken / "final_networks.pt").exists()
    logs = []
    resumed = Trainer(config(retire=True, checkpoint_every=10), broken, log=logs.append)
    assert len(resumed.live) == seen[0] and resumed.env.batch_size[0] == seen[0]
    resumed.run()
    assert any("resumed from" in line for line in logs)
    a = torch.load(whole / "final_networks.pt", weights_only=False)
    b = torch.load(broken / "final_networks.pt", weights_only=False)
    for name in a["params"]:
        assert torch.equal(a["params"][name], b["params"][name]), name
    assert torch.equal(a["env_steps"], b["env_steps"])
    assert (whole / "episodes.csv").read_text() == (broken / "episodes.csv").read_text()
    assert (
        json.loads((whole / "result.json").read_text())["env_steps"]
        == json.loads((broken / "result.json").read_text())["env_steps"]
    )


def test_subsets_carry_the_worlds_and_learners_of_the_chosen_replicas():
    torch.manual_seed(0)
    env = BoxPushEnv(batch_size=4, n_agents=2, seed=0)
    learners = IQLearners(IQLConfig(target_update_steps=7), (4, 2), 76)
    td = env.reset()
    for _ in range(50):
        learners.act(td)
        out, td = env.step_and_maybe_reset(td)
        learners.observe(out)
        if learners.ready():
            learners.update()
    keep = torch.tensor([3, 1])
    sub_env, sub = env.subset(keep.numpy()), learners.subset(keep)
    assert np.allclose(sub_env.physics.position, env.physics.position[[3, 1]], rtol=0, atol=1e-9)
    assert np.array_equal(sub_env.physics.velocity, env.physics.velocity[[3, 1]])
    assert torch.equal(sub_env.steps, env.steps[keep])
    assert torch.equal(sub_env.observe()["agents", "observation"], env.observe()["agents", "observation"][keep])
    for name in ("w1", "b2", "wa"):
        assert torch.equal(getattr(sub.qnet, name), getattr(learners.qnet, name)[keep])
    target = lambda l: l.loss.target_value_network_params["module", "0", "module", "w2"]
    assert torch.equal(target(sub), target(learners)[keep])
    adam, sub_adam = learners.optimizer.state_dict()["state"][2], sub.optimizer.state_dict()["state"][2]
    assert torch.equal(sub_adam["exp_avg_sq"], adam["exp_avg_sq"][keep]) and sub_adam["step"] == adam["step"]
    assert len(sub.memory) == len(learners.memory) == 50
    # Only the written rows: the rest of a lazy storage is torch.empty memory, whose garbage may hold NaNs.
    stored = lambda l: l.memory._storage._storage["next", "observation"][: len(l.memory)]
    assert torch.equal(stored(sub), stored(learners)[:, keep])
    assert sub.epsilon == learners.epsilon and sub.target_sync.counter == learners.target_sync.counter
    with pytest.raises(IndexError, match="world indices"):
        env.subset([4])


def test_a_checkpoint_of_another_release_is_refused_in_one_line_and_left_as_it_is(tmp_path):
    """This release converts no checkpoint of another: one that a release before it wrote (another format
    mark), or one whose summed episode terms differ, is refused naming the folder, and nothing is written."""
    from boxpush.training import checkpoint as ckpt
    from boxpush.training.checkpoint import CheckpointError

    run = tmp_path / "run"
    trainer = Trainer(config(retire=False, checkpoint_every=30), run, log=lambda *_: None)
    real_save = trainer.save

    def save_then_die():
        real_save()
        raise Killed()

    trainer.save = save_then_die
    with pytest.raises(Killed):
        trainer.run()
    state = ckpt.load_checkpoint(run)
    raw = torch.load(run / ckpt.CHECKPOINT, weights_only=True)
    torch.save({**raw, "mark": "boxpush.checkpoint/1"}, run / ckpt.CHECKPOINT)
    files = lambda: {p.name: p.read_bytes() for p in run.iterdir() if p.is_file() and p.name != ckpt.LOCK}
    before = files()
    with pytest.raises(
        CheckpointError, match=r"written by another boxpush release \(boxpush.checkpoint/1; this one reads"
    ):
        Trainer(config(retire=False, checkpoint_every=30), run, log=lambda *_: None)
    assert files() == before
    ckpt.save_checkpoint({**state, "acc_keys": state["acc_keys"][:-1]}, run)
    with pytest.raises(CheckpointError, match="sums other episode terms"):
        Trainer(config(retire=False, checkpoint_every=30), run, log=lambda *_: None)
    ckpt.save_checkpoint(state, run)  # the same release's checkpoint resumes
    resumed = Trainer(config(retire=False, checkpoint_every=30), run, log=lambda *_: None)
    assert resumed.step == 30 and len(resumed.run()["final_scores"]) == 4
    # a finished run, its checkpoints deleted, whose run.json lacks a group of this release (as those from
    # before logger= do)
    import json

    for name in (ckpt.CHECKPOINT, ckpt.PREVIOUS):
        (run / name).unlink(missing_ok=True)
    recorded = json.loads((run / "run.json").read_text())
    del recorded["config"]["logger"]
    (run / "run.json").write_text(json.dumps(recorded))
    with pytest.raises(
        CheckpointError, match=r"holds a run of another boxpush release \(its configuration has no logger.backend"
    ):
        Trainer(config(retire=False, checkpoint_every=30), run, log=lambda *_: None)


def test_episode_records_hold_the_box_mean_angular_speed_of_each_episode(tmp_path):
    """episodes.csv's ``angular_speed`` is the mean over the episode's steps of the env's per-step |ω|
    (``("info", "angular_speed")``), recomputed here from every step the trainer took."""
    cfg = helpers.short_run_config(seeds=2, episodes=6, retire_finished=False)
    trainer = Trainer(cfg, tmp_path / "run", log=lambda *_: None)
    real_step = trainer.env.step_and_maybe_reset
    total, steps, expected = [0.0, 0.0], [0, 0], {0: [], 1: []}

    def recording_step(td):
        out, nxt = real_step(td)
        speed = out["next", "info", "angular_speed"].squeeze(-1).tolist()
        done = out["next", "done"].squeeze(-1).tolist()
        for world in (0, 1):
            total[world] += speed[world]
            steps[world] += 1
            if done[world]:
                expected[world].append(total[world] / steps[world])
                total[world], steps[world] = 0.0, 0
        return out, nxt

    trainer.env.step_and_maybe_reset = recording_step
    trainer.run()
    rows = list(csv.DictReader((tmp_path / "run" / "episodes.csv").open()))
    for replica in (0, 1):
        recorded = [float(r["angular_speed"]) for r in rows if int(r["replica"]) == replica]
        assert len(recorded) == 6
        assert recorded == pytest.approx(expected[replica][:6], rel=1e-5, abs=1e-9)
    assert max(float(r["angular_speed"]) for r in rows) > 0.005  # random pushes turn the box
