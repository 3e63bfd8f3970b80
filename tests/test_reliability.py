"""Reliability (issue 13): no input, crash, signal or second process loses or mislabels a run's data.

Each test reproduces one finding of the issue; the numbers in the section titles are the issue's. Most run
the trainer in this process (a few hundred env steps); train.py, plot.py and evaluate.py run as
subprocesses only where the exit code and the one-line message are what is tested.
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import helpers
import numpy as np
import pytest
import torch

from boxpush.config import EVAL_SEED_OFFSET, RunConfig
from boxpush.errors import ConfigError
from boxpush.learners.iql import NumericalError
from boxpush.training import checkpoint as ckpt
from boxpush.training.logging import RecordsError
from boxpush.training.resources import ResourceError, training_memory
from boxpush.training.trainer import Trainer

ROOT = helpers.ROOT
TINY = [
    "env.n_agents=2",
    "train.n_seeds=2",
    "train.episodes=8",
    "algo.eps_steps=300",
    "train.eval_every_steps=0",
    "train.final_eval_episodes=2",
    "train.log_every_steps=100",
    "train.progress=false",
]


def config(episodes=12, checkpoint_every=20, seeds=3, **train) -> RunConfig:
    return helpers.short_run_config(episodes=episodes, checkpoint_every=checkpoint_every, seeds=seeds, **train)


Killed = helpers.Killed


def run_until_checkpoints(run_dir: Path, k: int, cfg: RunConfig | None = None) -> Trainer:
    return helpers.run_until_checkpoints(run_dir, k, cfg or config())


assert_same = helpers.assert_same_run


@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> Path:
    """The uninterrupted run that interrupted ones must equal."""
    run = tmp_path_factory.mktemp("whole") / "run"
    Trainer(config(), run, log=lambda *_: None).run()
    return run


def run_py(script, *args, timeout=120, env=None):
    return helpers.run_script(script, *args, timeout=timeout, env=env)


def one_line_error(proc, *fragments, code=2):
    """The process failed with exit ``code`` and one ``boxpush: error:`` line holding every fragment."""
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "[torchrl]" not in line]
    assert proc.returncode == code, (proc.returncode, proc.stdout[-1500:], proc.stderr[-1500:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("boxpush: error: "), proc.stderr[-3000:]
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished train.py run, inside a sweep-like folder (copy it before changing it)."""
    run = tmp_path_factory.mktemp("sweep") / "n2_s0_full_j0"
    proc = run_py("train.py", *TINY, f"hydra.run.dir={run}", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return run


# ---------------------------------------------------------------------------------------------------------- 1
def test_an_unreadable_newest_checkpoint_never_replaces_the_good_one(tmp_path, whole):
    run = tmp_path / "run"
    run_until_checkpoints(run, 3)
    good = (run / ckpt.PREVIOUS).read_bytes()
    data = (run / ckpt.CHECKPOINT).read_bytes()
    (run / ckpt.CHECKPOINT).write_bytes(data[: len(data) // 2])  # cut short, as by a full disk
    stale = run / ".checkpoint.pt.tmp-99999"  # a write that was killed
    stale.write_bytes(b"half a checkpoint")
    logs = []
    trainer = Trainer(config(), run, log=logs.append)
    assert not stale.exists()
    resumed = [line for line in logs if line.startswith("resumed from")]
    assert resumed and resumed[0].startswith(f"resumed from {run / ckpt.PREVIOUS} ")  # the file it actually used
    trainer.save()  # the unreadable file must not be rotated over the good one
    assert (run / ckpt.PREVIOUS).read_bytes() == good
    assert ckpt.load_checkpoint(run)["step"] == trainer.step
    trainer.run()
    assert_same(whole, run)


# ---------------------------------------------------------------------------------------------------------- 2
@pytest.mark.parametrize("damage", ["deleted", "cut short", "garbage of the same size", "garbage prefix"])
def test_damaged_episode_records_are_refused_on_resume_naming_the_file(tmp_path, damage):
    run = tmp_path / "run"
    run_until_checkpoints(run, 3)
    path = run / "episodes.csv"
    text = path.read_bytes()
    size = ckpt.load_checkpoint(run)["records"]["size"]
    assert size > 200
    if damage == "deleted":
        path.unlink()
    elif damage == "cut short":
        path.write_bytes(text[: size // 2])
    elif damage == "garbage of the same size":
        path.write_bytes(b"x" * len(text))
    else:
        path.write_bytes(b"a,b\n1,2\n" + text[8:])
    before = path.read_bytes() if path.exists() else None
    with pytest.raises(RecordsError, match=f"{path} does not match the run's checkpoint"):
        Trainer(config(), run, log=lambda *_: None)
    after = path.read_bytes() if path.exists() else None
    assert after == before or (before is None and after == b"")  # untouched: no NUL padding, no rows added
    assert b"\x00" not in (after or b"")


def test_records_written_after_the_checkpoint_are_dropped_and_rewritten(tmp_path, whole):
    run = tmp_path / "run"
    run_until_checkpoints(run, 2)
    with open(run / "episodes.csv", "a") as f:  # rows of steps after the checkpoint, as when killed between checkpoints
        f.write("0,99,999,1,0,0,0,0,0,0,0,0,0\n")
    Trainer(config(), run, log=lambda *_: None).run()
    assert_same(whole, run)


def test_train_py_stops_with_one_line_on_damaged_records(tmp_path, finished):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    (run / "result.json").unlink()
    (run / ckpt.FINAL).unlink()
    (run / "episodes.csv").write_bytes(b"garbage\n")
    proc = run_py("train.py", *TINY, f"hydra.run.dir={run}")
    one_line_error(proc, f"{run / 'episodes.csv'} does not match the run's checkpoint")
    assert (run / "episodes.csv").read_bytes() == b"garbage\n"


def test_plot_curves_names_unreadable_records(tmp_path, finished, capsys):
    from boxpush.analysis.cli import main

    run = tmp_path / "run"
    shutil.copytree(finished, run)
    (run / "episodes.csv").write_bytes(b"\x00" * 500 + b"1,2,3\n")  # as the old resume left it
    assert main(["curves", str(run), "--out", str(tmp_path / "c.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"boxpush: error: {run / 'episodes.csv'} is not readable episode records") and "\n" not in err


# ---------------------------------------------------------------------------------------------------------- 3
def test_a_refused_resume_does_not_relabel_the_run(tmp_path, finished):
    from boxpush.analysis.curves import run_info
    from boxpush.training.sweep import summarize

    sweep = tmp_path / "sweep"
    run = sweep / "n2_s0_full_j0"
    shutil.copytree(finished, run)
    hydra_before = (run / ".hydra" / "config.yaml").read_text()
    assert "${" not in hydra_before and "\nname: quick\n" in hydra_before  # saved resolved, as the run used it
    proc = run_py("train.py", *TINY, "reward=no_rotation", f"hydra.run.dir={run}")
    one_line_error(proc, "holds a run with another configuration", "reward.rotation: 0.1 -> 0.0")
    assert (run / ".hydra" / "config.yaml").read_text() == hydra_before  # what Hydra rewrote is put back
    (row,) = summarize(sweep, quiet=True)
    assert row["reward"] == "full" and row["reward_rotation"] == 0.1 and row["status"] == "finished"
    assert run_info(run)["rotation"] == 0.1
    # even where .hydra/ says otherwise (as Hydra leaves it after a refused start), the run's own file wins
    (run / ".hydra" / "config.yaml").write_text(hydra_before.replace("rotation: 0.1", "rotation: 0.0"))
    assert summarize(sweep, quiet=True)[0]["reward_rotation"] == 0.1 and run_info(run)["rotation"] == 0.1


# ---------------------------------------------------------------------------------------------------------- 4
def test_a_folder_with_files_but_no_run_is_refused_and_left_alone(tmp_path):
    run = tmp_path / "mine"
    (run / "tb").mkdir(parents=True)
    (run / "tb" / "events.user").write_text("my events")
    (run / "result.json").write_text('{"mine": true}')
    proc = run_py("train.py", *TINY, f"hydra.run.dir={run}")
    one_line_error(proc, f"{run} holds files but no boxpush run of its own", "result.json", "tb/")
    assert (run / "tb" / "events.user").read_text() == "my events"
    assert (run / "result.json").read_text() == '{"mine": true}'
    assert not (run / "episodes.csv").exists() and not (run / "run.json").exists()


def test_a_finished_run_without_checkpoints_is_reported_not_retrained(tmp_path, finished):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    for name in (ckpt.CHECKPOINT, ckpt.PREVIOUS):
        (run / name).unlink(missing_ok=True)  # deleted to save disk
    kept = {p: (run / p).read_bytes() for p in (ckpt.FINAL, "episodes.csv", "result.json")}
    proc = run_py("train.py", *TINY, f"hydra.run.dir={run}")
    assert proc.returncode == 0 and "already finished" in proc.stdout, proc.stderr[-2000:]
    proc = run_py("train.py", *TINY, "seed=1", f"hydra.run.dir={run}")
    one_line_error(proc, "holds a run with another configuration", "seed: 0 -> 1")
    assert {p: (run / p).read_bytes() for p in kept} == kept


def test_an_older_finished_run_without_checkpoints_or_run_json_is_refused(tmp_path, whole):
    run = tmp_path / "run"
    shutil.copytree(whole, run)
    for name in (ckpt.CHECKPOINT, ckpt.PREVIOUS, "run.json"):
        (run / name).unlink(missing_ok=True)
    kept = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file() and p.name != ckpt.LOCK}
    with pytest.raises(ckpt.CheckpointError, match="holds a finished run from before run.json existed"):
        Trainer(config(), run, log=lambda *_: None)
    assert {p: (run / p).read_bytes() for p in kept} == kept


# ---------------------------------------------------------------------------------------------------------- 5
def test_one_process_per_run_folder(tmp_path):
    run = tmp_path / "run"
    first = Trainer(config(), run, log=lambda *_: None)
    with pytest.raises(ckpt.RunLocked, match="in use by another train.py"):
        Trainer(config(), run, log=lambda *_: None)
    first.run()  # the lock goes with the run
    Trainer(config(), run, log=lambda *_: None).run()
    # across processes, and gone with a killed holder
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from boxpush.training.checkpoint import RunLock; "
            f"lock = RunLock({str(run)!r}); print('locked', flush=True); time.sleep(60)",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "locked"
    records = (run / "episodes.csv").read_bytes()
    proc = run_py("train.py", *TINY, f"hydra.run.dir={run}")
    one_line_error(proc, f"{run} is in use by another train.py (pid {holder.pid})")
    assert (run / "episodes.csv").read_bytes() == records
    holder.kill()
    holder.wait()
    ckpt.RunLock(run).release()  # the kernel dropped the dead process's lock


# ---------------------------------------------------------------------------------------------------------- 6
class Payload:
    """Pickles into a call that creates a marker file: what a malicious shared file would do."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').close()",))


def test_shared_files_cannot_run_code(tmp_path, capsys):
    from boxpush.analysis.cli import main as plot_main

    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"format": ckpt.FINAL_FORMAT, "params": {}, "evil": Payload(marker)}, run / ckpt.FINAL)
    proc = run_py("evaluate.py", f"sources=[{run}]", "test_sizes=[2]", "episodes=2", f"output_dir={tmp_path / 'out'}")
    one_line_error(proc, str(run / ckpt.FINAL), "refused to run it")
    (run / "episodes.csv").write_text("replica,episode\n")
    assert plot_main(["trajectory", str(run)]) == 2
    assert "refused to run it" in capsys.readouterr().err
    torch.save({"mark": ckpt.CHECKPOINT_FORMAT, "state": {"evil": Payload(marker)}}, run / ckpt.CHECKPOINT)
    with pytest.raises(ckpt.CheckpointError, match="refused to run it"):
        ckpt.load_checkpoint(run, warn=lambda *_: None)
    assert not marker.exists()


def test_real_checkpoints_and_final_networks_load_weights_only(tmp_path):
    """What the trainer writes (learners' and TorchRL's state dicts, the worlds' physics, after replicas
    retired) loads with weights_only=True."""
    run = tmp_path / "run"
    trainer = Trainer(config(), run, log=lambda *_: None)
    real_save = trainer.save

    def save():  # die at the first checkpoint after a replica retired
        real_save()
        if len(trainer.live) < trainer.S:
            raise Killed()

    trainer.save = save
    with pytest.raises(Killed):
        trainer.run()
    raw = torch.load(run / ckpt.CHECKPOINT, weights_only=True)
    state = ckpt.load_checkpoint(run)
    assert isinstance(state["env"]["physics"]["position"], np.ndarray)
    assert np.array_equal(
        state["env"]["physics"]["position"], raw["state"]["env"]["physics"]["position"]["__numpy__"].numpy()
    )
    Trainer(config(), run, log=lambda *_: None).run()
    assert ckpt.load_final(run)["n_seeds"] == 3


# ---------------------------------------------------------------------------------------------------------- 7
def interrupt_at(trainer: Trainer, step: int, signum: int) -> None:
    real = trainer.learners.update

    def update():
        if trainer.step == step:
            os.kill(os.getpid(), signum)  # arrives in the middle of a step
        return real()

    trainer.learners.update = update


class Previous(Exception):
    pass


def test_sigterm_checkpoints_at_the_step_boundary_and_resumes_bit_for_bit(tmp_path, whole):
    def previous(signum, frame):  # a handler installed before the run: SIGTERM must not reach it
        raise Previous()

    old = signal.signal(signal.SIGTERM, previous)
    try:
        run, logs = tmp_path / "run", []
        trainer = Trainer(config(), run, log=logs.append)
        interrupt_at(trainer, 57, signal.SIGTERM)
        with pytest.raises(SystemExit) as stop:
            trainer.run()
        assert stop.value.code == 128 + signal.SIGTERM
        assert signal.getsignal(signal.SIGTERM) is previous  # restored when the loop ended
        assert logs[-1] == (
            f"boxpush: stopped by SIGTERM at env step 57; checkpoint {run / ckpt.CHECKPOINT}; "
            "run the same command again to resume"
        )
        assert ckpt.load_checkpoint(run)["step"] == 57
    finally:
        signal.signal(signal.SIGTERM, old)
    Trainer(config(), run, log=lambda *_: None).run()
    assert_same(whole, run)


def test_sigusr2_checkpoints_then_calls_the_previous_handler(tmp_path, whole):
    calls = []

    def requeue(signum, frame):  # what submitit's handler does: requeue the job and exit
        calls.append((signum, ckpt.load_checkpoint(tmp_path / "run")["step"]))
        raise Previous()

    old = signal.signal(signal.SIGUSR2, requeue)
    try:
        trainer = Trainer(config(), tmp_path / "run", log=lambda *_: None)
        interrupt_at(trainer, 33, signal.SIGUSR2)
        with pytest.raises(Previous):
            trainer.run()
        assert calls == [(signal.SIGUSR2, 33)]
        assert signal.getsignal(signal.SIGUSR2) is requeue
    finally:
        signal.signal(signal.SIGUSR2, old)
    Trainer(config(), tmp_path / "run", log=lambda *_: None).run()
    assert_same(whole, tmp_path / "run")


def test_ctrl_c_of_train_py_checkpoints_and_exits_with_one_line(tmp_path):
    run = tmp_path / "run"
    args = [*TINY, "train.episodes=200", "train.checkpoint_every_steps=50"]
    proc = subprocess.Popen(
        [sys.executable, "train.py", *args, f"hydra.run.dir={run}"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while not (run / ckpt.CHECKPOINT).exists():
        assert proc.poll() is None and time.time() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGINT, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-2000:]
    stops = [line for line in out.splitlines() if line.startswith("boxpush: stopped by SIGINT at env step ")]
    assert len(stops) == 1 and str(run / ckpt.CHECKPOINT) in stops[0], out[-2000:]
    step = int(stops[0].split("env step ")[1].split(";")[0].replace(",", ""))
    assert ckpt.load_checkpoint(run)["step"] == step
    assert not (run / ckpt.FINAL).exists()


# ---------------------------------------------------------------------------------------------------------- 8
@pytest.mark.parametrize(
    "override, message",
    [
        (
            "seed=18446744073709551615",
            "seed must be in [0, 18446744073708551612]",
        ),  # 2**64 - 1: the test worlds add an offset
        ("algo.lr=inf", "every number must be finite: algo.lr (inf)"),
        ("train.n_seeds=1000000", "this run needs about"),  # terabytes: refused before any world is built
        # a key Hydra adds with "+" although no schema declares it (to_object would drop it without a word)
        ("+env.n_agnts=3", "unknown key: env.n_agnts (did you mean env.n_agents?)"),
        ("+algo.learning_rate=0.1", "unknown key: algo.learning_rate"),
        # what Hydra finds while composing (it would print several lines and exit 1): boxpush's one line, exit 2
        ("env.n_agnts=3", "unknown key: env.n_agnts (did you mean env.n_agents?)"),
        ("algo=iqll", "Could not find 'algo/iqll' (choose one of: iql, qmix, vdn)"),
        ("env.n_agents=abc", "env.n_agents=abc: Value 'abc' of type 'str' could not be converted to Integer"),
        ("env.n_agents=[1,", "cannot parse the override 'env.n_agents=[1,'"),
        # the task layer's checks (tests/test_tasks.py has them all): each one line, before any world is built
        ("task=u", "Could not find 'task/u' (choose one of: l, line, t, t_moving_target, t_obstacles, t_passage)"),
        ("task.goal.face=front", "task.goal.face must be one of left, right, bottom, top, got 'front'"),
        ("task.obstacles=[{size:[60,60],position:[610,400]}]", "task.target overlaps task.obstacles[0]"),
        ("task.start.position=[40,400]", "task.start.position [40.0, 400.0] (with jitter 20.0 px, 10.0°) lets the box"),
    ],
)
def test_bad_input_stops_at_start_up_with_one_line_and_leaves_no_folder(tmp_path, override, message):
    proc = run_py("train.py", *TINY, override, f"hydra.run.dir={tmp_path / 'run'}")
    one_line_error(proc, message)
    assert "run folder:" not in proc.stdout, proc.stdout[-2000:]  # refused before the trainer started its loop
    assert not (tmp_path / "run").exists()


def test_every_seed_accepted_reaches_the_end(tmp_path):
    cfg = config(episodes=1, checkpoint_every=0, seeds=1)
    for seed in (2**64, 2**64 - EVAL_SEED_OFFSET, -1):  # torch refuses 2**64; the test worlds add the offset
        with pytest.raises(ConfigError, match="seed must be in"):
            RunConfig(cfg.env, cfg.task, cfg.reward, cfg.algo, cfg.train, seed=seed)
    top = RunConfig(cfg.env, cfg.task, cfg.reward, cfg.algo, cfg.train, seed=2**64 - 1 - EVAL_SEED_OFFSET)
    assert Trainer(top, tmp_path / "run", log=lambda *_: None).run()["seed"] == top.seed  # final evaluation included


def test_training_flushes_subnormals_and_leaves_the_process_as_it_found_it(tmp_path):
    from boxpush.training.trainer import flushing_denormals

    assert not flushing_denormals()
    trainer = Trainer(config(episodes=2, checkpoint_every=0, seeds=1), tmp_path / "run", log=lambda *_: None)
    assert flushing_denormals()  # train.flush_denormal: true, the default
    trainer.run()
    assert not flushing_denormals()  # code run after training (another test, a notebook cell) keeps IEEE floats


def test_memory_estimate_matches_the_replay_memory_and_refuses_what_does_not_fit(tmp_path):
    cfg = config(seeds=2)
    trainer = Trainer(cfg, tmp_path / "run", log=lambda *_: None)
    td = trainer.env.reset()
    trainer.learners.act(td)
    trainer.learners.observe(trainer.env.step_and_maybe_reset(td)[0])  # the storage is allocated at the first write
    storage = trainer.learners.memory._storage._storage
    stored = sum(v.numel() * v.element_size() for v in storage.values(include_nested=True, leaves_only=True))
    # an upper bound (so what it admits fits) that is not far off: the learners' storage layout may change
    assert stored <= training_memory(cfg)["replay memories"] <= 1.5 * stored
    from boxpush.training.resources import require_memory

    with pytest.raises(ResourceError, match=r"needs about .* but only 1 MB is available"):
        require_memory(training_memory(cfg), "this run", "use fewer replicas", available=10**6)


def test_evaluate_refuses_what_does_not_fit_and_malformed_summaries(tmp_path, finished):
    from boxpush.evaluation.schema import TransferConfig
    from boxpush.evaluation.sources import EvaluationError, find_network_files
    from boxpush.evaluation.transfer import evaluate_transfer

    with pytest.raises(EvaluationError, match="test team size 100000 needs about"):
        evaluate_transfer(TransferConfig(sources=[str(finished)], test_sizes=[100000]), log=lambda *_: None)
    for jobs in ('"x"', '[{"status": "finished", "networks": 5}]', "[7]", '[{"status": ["finished"]}]'):
        (tmp_path / "summary.json").write_text(f'{{"jobs": {jobs}}}')
        with pytest.raises(EvaluationError, match="is not a sweep summary"):
            find_network_files(tmp_path / "summary.json")
    with pytest.raises(ConfigError, match="seed must be in"):
        TransferConfig(sources=["x"], seed=2**64)
    # nested deeper than Python's json decoder recurses: named like any malformed file, no RecursionError
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(EvaluationError, match="deep.json is not a transfer.json .*RecursionError"):
        evaluate_transfer(
            TransferConfig(sources=[str(finished)], add_rows_from=[str(tmp_path / "deep.json")]), log=lambda *_: None
        )
    with pytest.raises(EvaluationError, match="deep.json is not valid JSON"):
        find_network_files(tmp_path / "deep.json")


@pytest.mark.parametrize(
    "override, message",
    [
        ("sources=[no-such-run]", "source no-such-run does not exist"),  # refused by the protocol, after Hydra's folder
        ("topk=3", "unknown key: topk (did you mean top_k?)"),  # refused by Hydra while composing
    ],
)
def test_a_refused_evaluation_is_one_line_and_leaves_no_folder(tmp_path, override, message):
    # in a fresh interpreter: evaluate.py's own imports, in its own order (tests/script_server.py)
    fresh = {"BOXPUSH_TESTS_FORK": "0"}
    proc = helpers.run_script(ROOT / "evaluate.py", override, cwd=tmp_path, timeout=120, env=fresh)
    one_line_error(proc, message)
    assert list(tmp_path.iterdir()) == []  # not even an empty outputs/transfer/


def test_a_full_disk_is_named_and_the_previous_checkpoint_kept(tmp_path, monkeypatch):
    run = tmp_path / "run"
    monkeypatch.setattr(ckpt, "_FAULT", "enospc-in-save:3")
    monkeypatch.setattr(ckpt, "_saves", 0)
    trainer = Trainer(config(), run, log=lambda *_: None)
    with pytest.raises(ckpt.CheckpointError, match=f"no space left on device while writing {run / ckpt.CHECKPOINT}"):
        trainer.run()
    assert (
        ckpt.load_checkpoint(run)["step"] == 40
        and torch.load(run / ckpt.PREVIOUS, weights_only=True)["state"]["step"] == 20
    )
    assert not list(run.glob(".*.tmp-*"))
    proc = run_py(
        "train.py",
        *TINY,
        "train.checkpoint_every_steps=20",
        f"hydra.run.dir={tmp_path / 'cli'}",
        env={"BOXPUSH_FAULT": "enospc-in-save:2"},
    )
    one_line_error(proc, "no space left on device")
    assert torch.load(tmp_path / "cli" / ckpt.CHECKPOINT, weights_only=True)["state"]["step"] == 20


@pytest.mark.parametrize(
    "every, message",
    [(0, "no checkpoint was written before it"), (20, "the last good checkpoint is {run}/checkpoint.pt (env step 40)")],
)
def test_the_nan_guard_names_the_checkpoint_kept_or_says_there_is_none(tmp_path, every, message):
    run = tmp_path / "run"
    trainer = Trainer(config(checkpoint_every=every), run, log=lambda *_: None)
    real = trainer.learners.update

    def update():
        loss = real()
        if trainer.step >= 45:
            loss[0, 0] = float("nan")
        return loss

    trainer.learners.update = update
    with pytest.raises(NumericalError, match=re.escape(message.format(run=run))):
        trainer.run()


def test_plot_py_bad_input_is_one_line_and_leaves_no_empty_folder(tmp_path, finished, capsys):
    from boxpush.analysis.cli import main

    assert main(["video", str(finished), "--fps", "0"]) == 2
    assert capsys.readouterr().err.strip() == "boxpush: error: --fps must be >= 1, got 0"
    run = tmp_path / "run"
    shutil.copytree(finished, run, ignore=shutil.ignore_patterns("figures"))
    (run / ckpt.FINAL).unlink()
    assert main(["video", str(run)]) == 2
    assert "no trained networks" in capsys.readouterr().err and not (run / "figures").exists()
    (run / ckpt.FINAL).write_bytes((finished / ckpt.FINAL).read_bytes()[:1000])  # cut short
    assert main(["trajectory", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"boxpush: error: {run / ckpt.FINAL} is unreadable") and "\n" not in err
    assert not (run / "figures").exists()
