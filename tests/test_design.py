"""design.py: a design search on Optuna. Its bad input (one line, exit 2, nothing written), a small search end
to end (trial folders, the study's records, the report), a worker stopped by a signal and a worker killed
outright (both resume: the trial is marked failed and its retry resumes the run folder from its checkpoint),
two workers on one study, pruning, and the trainer's env-step budget the trials use.
(Two workers on Slurm: tests/test_slurm.py.)"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import helpers
import optuna
import pytest
import yaml
from optuna.trial import TrialState

from boxpush.design.storage import fail_stale_trials, worker_id
from boxpush.errors import ConfigError

DESIGN = helpers.DESIGN
TINY = helpers.TINY_TRIAL
search_args = helpers.design_args


def load(folder: Path, study: str):
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna.load_study(study_name=study, storage=f"sqlite:///{folder / 'outputs/design' / study}.db")


def preset(folder: Path, name: str, **changes) -> list[str]:
    """``conf/design/reward.yaml`` with ``changes`` as ``folder/design/<name>.yaml``, as a user writes a search
    of their own; returns the overrides that select it (``hydra.searchpath`` adds the folder)."""
    cfg = yaml.safe_load((helpers.ROOT / "conf/design/reward.yaml").read_text())
    if "params" in changes:  # a space of its own: the preset's baseline names the preset's axes
        cfg["baseline"] = {}
    cfg.update(changes)
    (folder / "design").mkdir(parents=True, exist_ok=True)
    (folder / "design" / f"{name}.yaml").write_text(yaml.safe_dump(cfg))
    return [f"hydra.searchpath=[file://{folder}]", f"design={name}"]


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"params": {"reward.distanse": {"low": 0.01, "high": 0.1}}}, "unknown key: reward.distanse (did you mean"),
        ({"params": {"reward.distance": {"low": 0.2, "high": 0.1}}}, "empty or inverted range (low=0.2, high=0.1)"),
        (
            {
                "params": {"algo.eps_steps": {"type": "int", "low": 100, "high": 50000}},
                "train_overrides": ["env.n_agents=2", "train.env_steps=20000", "train.episodes=100000"],
            },
            "the trial budget (train.env_steps=20,000) ends before ε is annealed (algo.eps_steps up to 50,000)",
        ),
        ({"storage": "postgresql://nohost.invalid/db"}, "cannot open the study storage postgresql://"),
    ],
)
def test_a_bad_search_fails_before_the_first_trial_with_one_line_and_writes_nothing(tmp_path, changes, message):
    work = tmp_path / "work"
    work.mkdir()
    proc = helpers.run_script(DESIGN, *preset(tmp_path / "conf", "bad", **changes), cwd=work)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("boxpush: error: "), proc.stderr
    assert message in lines[0]
    assert list(work.iterdir()) == [], "a refused search wrote files"


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"params": {"reward.distance": {"low": 0.1, "high": 0.1}}}, "empty or inverted range (low=0.1, high=0.1)"),
        ({"params": {"reward.distance": {"low": 0.0, "high": 0.1, "log": True}}}, "a log-scale range must be above 0"),
        ({"params": {"algo.batch_size": {"type": "categorical", "choices": []}}}, "non-empty list of choices"),
        (
            {"params": {"algo.batch_size": {"type": "int", "low": 1.5, "high": 4}}},
            "an int axis needs whole low and high",
        ),
        ({"params": {"reward.goal": {"low": -5.0, "high": 10.0}}}, "reward.goal must be >= 0"),
        ({"params": {}}, "design.params is empty"),
        ({"storage": "sqlite:////nonexistent/folder/s.db"}, "the folder /nonexistent/folder does not exist"),
        ({"storage": "nowhere"}, "give sqlite, journal, journal:<file> or a database URL"),
        ({"trials": 0}, "design.trials must be >= 1"),
        ({"objective": "score_and_steps"}, "Optuna prunes single-objective studies only"),
        ({"baseline": {"reward.rotation": 0.7}}, "reward.rotation=0.7 is outside its axis"),
        ({"train_overrides": ["seed=3"]}, "the search sets each trial's seed, name and run folder itself"),
        ({"train_overrides": ["reward.goal=3"]}, "sets reward.goal, which design.params searches"),
        ({"train_overrides": ["env.n_agents=8", "train.env_steps=3000"]}, "train.env_steps (3,000) ends before ε"),
        (
            {"train_overrides": ["train.env_steps=20000", "train.eval_every_steps=0"]},
            "the pruner reads the periodic greedy evaluations, but train.eval_every_steps=0 makes none",
        ),
        ({"pruner_warmup_steps": 20000}, "design.pruner_warmup_steps (20,000) is not below the budget"),
        ({"params": {"algo.hidden": {"type": "categorical", "choices": [[64], [128]]}}}, "choices must be numbers"),
    ],
)
def test_every_bad_search_is_named_in_one_line(tmp_path, changes, message):
    """The same validation as design.py's (entry.validate), in this process: each mistake and its message."""
    from hydra import compose, initialize_config_dir

    from boxpush.config import register
    from boxpush.design.entry import validate

    register()
    overrides = preset(tmp_path, "bad", **changes)
    with initialize_config_dir(config_dir=str(helpers.ROOT / "conf"), version_base="1.3"):
        with pytest.raises(ConfigError) as err:
            validate(compose("design_search", overrides=overrides))
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("name", sorted(p.stem for p in (helpers.ROOT / "conf/design").glob("*.yaml")))
def test_every_preset_sets_every_key_and_passes_its_own_validation(name):
    """DesignConfig has no defaults: each preset is the one definition of its search, whole."""
    from dataclasses import fields

    from hydra import compose, initialize_config_dir

    from boxpush.config import register
    from boxpush.design.entry import validate
    from boxpush.design.schema import DesignConfig

    cfg = yaml.safe_load((helpers.ROOT / "conf/design" / f"{name}.yaml").read_text())
    assert set(cfg) == {f.name for f in fields(DesignConfig)}
    register()
    with initialize_config_dir(config_dir=str(helpers.ROOT / "conf"), version_base="1.3"):
        design = validate(compose("design_search", overrides=[f"design={name}"])).design
    assert design.baseline and set(design.baseline) == set(design.params)


def test_a_refused_multirun_starts_no_worker_and_writes_nothing(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    bad = preset(tmp_path / "conf", "bad", params={"reward.distance": {"low": 0.2, "high": 0.1}})
    proc = helpers.run_script(DESIGN, "-m", "worker=0,1", *bad, cwd=work)
    assert proc.returncode == 2 and "empty or inverted range" in proc.stderr, proc.stderr
    assert list(work.iterdir()) == []


@pytest.mark.slow
def test_a_small_search_on_two_workers_runs_its_trials_as_run_folders_and_reports_them(tmp_path):
    """Two local workers on one study: every trial run once, by either; each a train.py run folder whose
    result the study records; the report and the confirmation of the best design."""
    proc = helpers.run_script(
        DESIGN, "-m", "worker=0,1", "hydra/launcher=local", *search_args("small", 3), cwd=tmp_path, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "worker 0 (" in proc.stdout and "worker 1 (" in proc.stdout
    study = load(tmp_path, "small")
    trials = study.get_trials()
    # 3 trials, or one more where both workers found the study one short at the same moment (docs/design_search.md)
    assert len(trials) in (3, 4) and all(t.state == TrialState.COMPLETE for t in trials)
    names = [f"{t.number:04d}" for t in trials]
    assert sorted(p.name for p in (tmp_path / "outputs/design/small/trials").iterdir()) == names
    assert len({t.user_attrs["run_dir"] for t in trials}) == len(trials)
    # the baseline (the paper's weights, conf/design/reward.yaml) is the first trial of a new study
    assert trials[0].params == {
        "reward.distance": 0.02,
        "reward.rotation": 0.1,
        "reward.collision": -10.0,
        "reward.goal": 100.0,
    }
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 3
    assert study.user_attrs["baseline"] == trials[0].params
    for t in trials:
        run = tmp_path / t.user_attrs["run_dir"]
        result = json.loads((run / "result.json").read_text())
        assert t.value == pytest.approx(result["final_score_mean"])
        assert t.user_attrs["final_scores"] == result["final_scores"] and len(result["final_scores"]) == 2
        assert t.user_attrs["seed"] == t.number and result["seed"] == t.number
        assert t.user_attrs["budget"] == "300 env steps" and result["env_steps"] == 300
        assert (run / "run.json").exists() and (run / "episodes.csv").exists() and (run / ".hydra/config.yaml").exists()
        assert not (run / "checkpoint.pt").exists(), "a finished trial's checkpoints are deleted"
        config = json.loads((run / "run.json").read_text())["config"]
        assert config["reward"]["goal"] == pytest.approx(t.params["reward.goal"])
        steps = [int(line.split(",")[0]) for line in (run / "design_evaluations.csv").read_text().split()[1:]]
        assert steps == [100, 200, 300] and sorted(t.intermediate_values) == steps
    # a finished study: running it again trains nothing
    again = helpers.run_script(DESIGN, *search_args("small", 3), cwd=tmp_path, timeout=300)
    assert again.returncode == 0 and f"{len(trials)} complete" in again.stdout and "design: trial" not in again.stdout
    report = helpers.run_script("-m", "boxpush.design", "report", "outputs/design/small.db", cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    out = tmp_path / "outputs/design/small/report"
    rows = (out / "trials.csv").read_text().splitlines()
    assert len(rows) == len(trials) + 1 and rows[0].startswith("number,state,score")
    for png in ("history.png", "slice.png", "importances.png", "contour.png"):
        assert (out / png).stat().st_size > 10_000, png
    summary = json.loads((out / "summary.json").read_text())
    assert summary["best"]["score"] == pytest.approx(study.best_value)
    # confirm: the best new design (never the baseline itself) against the base design, on held-out seeds
    confirm = helpers.run_script(
        "-m",
        "boxpush.design",
        "confirm",
        "outputs/design/small.db",
        "--replicas",
        "2",
        "--jobs",
        "1",
        cwd=tmp_path,
        timeout=600,
    )
    assert confirm.returncode == 0, confirm.stderr[-3000:]
    c = json.loads((tmp_path / "outputs/design/small/confirm/confirm.json").read_text())
    best = max(trials[1:], key=lambda t: t.value)
    assert set(c["designs"]) == {f"best_t{best.number:04d}", "base"} and c["seed"] == 1_000_000
    # the base design: the shared overrides and the study's baseline (the paper's weights)
    paper = ["reward.distance=0.02", "reward.rotation=0.1", "reward.collision=-10.0", "reward.goal=100.0"]
    assert c["designs"]["base"] == [*TINY, *paper]
    assert c["best_minus_base"]["n"] == [2, 2]
    assert c["best_minus_base"]["difference"] == pytest.approx(
        sum(c["scores"][f"best_t{best.number:04d}"]) / 2 - sum(c["scores"]["base"]) / 2
    )


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 240) -> None:
    t0 = time.perf_counter()
    while not path.exists():
        assert proc.poll() is None, f"the worker ended early: {proc.communicate()}"
        assert time.perf_counter() - t0 < timeout, f"{path} never appeared"
        time.sleep(0.2)


@pytest.mark.slow
@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGKILL])
def test_a_stopped_or_killed_worker_resumes_its_trial_from_the_checkpoint(tmp_path, stop):
    """SIGTERM (a pre-emption): the trainer checkpoints, the trial is marked failed and queued again at once.
    SIGKILL: nothing runs; the next worker finds the trial's worker gone, marks it failed and queues it
    again. Either way the retry trains in the same folder, from its checkpoint, and the study has no
    trial left running."""
    long = [o for o in TINY if not o.startswith("train.env_steps")] + ["train.env_steps=700"]
    args = search_args("stop", 1, long, "design.baseline={}")
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    proc = subprocess.Popen(
        [sys.executable, str(DESIGN), *args],
        cwd=tmp_path,
        env=env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    wait_for(tmp_path / "outputs/design/stop/trials/0000/checkpoint.pt", proc)
    time.sleep(1.0)
    proc.send_signal(stop)
    proc.communicate(timeout=120)
    states = [t.state for t in load(tmp_path, "stop").get_trials()]
    assert states == ([TrialState.FAIL, TrialState.WAITING] if stop == signal.SIGTERM else [TrialState.RUNNING])
    again = helpers.run_script(DESIGN, *args, cwd=tmp_path, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    trials = load(tmp_path, "stop").get_trials()
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.COMPLETE]
    failed, retry = trials
    assert retry.params == failed.params and retry.user_attrs["seed"] == 0
    assert retry.user_attrs["run_dir"] == failed.user_attrs["run_dir"]
    log = (tmp_path / failed.user_attrs["run_dir"] / "train.log").read_text()
    assert "resumed from" in log and "at env step 0 " not in log
    assert "retry of trial 0" in again.stdout
    if stop == signal.SIGKILL:
        assert "its worker process is gone" in again.stdout
    result = json.loads((tmp_path / failed.user_attrs["run_dir"] / "result.json").read_text())
    assert retry.value == pytest.approx(result["final_score_mean"]) and result["env_steps"] == 700


def _study_with_a_running_trial(tmp_path, worker: str, beat: float | None):
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}", study_name="s")
    trial = study.ask()
    trial.suggest_float("x", 0.0, 1.0)
    trial.set_user_attr("worker", worker)
    if beat is not None:
        trial.set_user_attr("heartbeat", beat)
    return study


def test_a_trial_whose_heartbeat_stopped_on_another_host_is_failed_and_queued_again(tmp_path):
    study = _study_with_a_running_trial(tmp_path, "another-host:123:456", time.time() - 400)
    assert fail_stale_trials(study, stale_after_s=300, max_retries=1, log=lambda m: None) == [0]
    t0, t1 = study.get_trials()
    assert (t0.state, t1.state) == (TrialState.FAIL, TrialState.WAITING) and t1.params == t0.params
    assert t0.user_attrs["reason"] == "stale: no heartbeat for 300 s"
    # the retry is nobody's yet: a copied worker or heartbeat would make it look stale once a worker takes it
    assert not {"worker", "heartbeat", "reason"} & set(t1.user_attrs)
    assert t1.system_attrs["retry_history"] == [0]
    # the retry fails too: with max_retries=1 it is not queued a third time
    study._storage.set_trial_state_values(t1._trial_id, TrialState.RUNNING)
    study._storage.set_trial_user_attr(t1._trial_id, "heartbeat", time.time() - 400)
    assert fail_stale_trials(study, stale_after_s=300, max_retries=1, log=lambda m: None) == [1]
    assert [t.state for t in study.get_trials()] == [TrialState.FAIL, TrialState.FAIL]


def test_a_live_trial_is_left_alone_and_a_gone_worker_here_is_found_at_once(tmp_path):
    study = _study_with_a_running_trial(tmp_path, "another-host:123:456", time.time())
    assert fail_stale_trials(study, stale_after_s=300, max_retries=1) == []
    assert fail_stale_trials(study, stale_after_s=300, max_retries=1) == []
    mine = worker_id()
    (tmp_path / "b").mkdir()
    study2 = _study_with_a_running_trial(tmp_path / "b", mine, time.time() - 400)
    # its heartbeat is old, but its worker (this process) runs here and is alive: slow writes, not a lost worker
    assert fail_stale_trials(study2, stale_after_s=300, max_retries=1) == []
    host, _, start = mine.split(":")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    study2._storage.set_trial_user_attr(study2.trials[0]._trial_id, "worker", f"{host}:{dead.pid}:{start}")
    assert fail_stale_trials(study2, stale_after_s=300, max_retries=1, log=lambda m: None) == [0]


@pytest.mark.slow
def test_a_pruned_trial_stops_at_its_evaluation_and_keeps_no_checkpoint(tmp_path, monkeypatch):
    """The worker in this process, with the pruner's verdict forced: the trainer stops at the first periodic
    evaluation (its hook raises), the trial is PRUNED with the step recorded, the search goes on."""
    from hydra import initialize_config_dir

    from boxpush.config import register
    from boxpush.design.entry import validate
    from boxpush.design.search import Worker

    register()
    monkeypatch.chdir(tmp_path)
    calls = []

    def prune_first(self):
        calls.append(self.number)
        return self.number == 0

    monkeypatch.setattr(optuna.trial.Trial, "should_prune", prune_first)
    with initialize_config_dir(config_dir=str(helpers.ROOT / "conf"), version_base="1.3"):
        from hydra import compose

        cfg = compose("design_search", overrides=search_args("pruned", 2))
        Worker(validate(cfg).design, log=lambda m: None).run()
    pruned, complete = load(tmp_path, "pruned").get_trials()
    assert (pruned.state, complete.state) == (TrialState.PRUNED, TrialState.COMPLETE)
    assert pruned.user_attrs["pruned_at_step"] == 100 and list(pruned.intermediate_values) == [100]
    run = tmp_path / pruned.user_attrs["run_dir"]
    assert not (run / "result.json").exists() and not (run / "checkpoint.pt").exists()
    # the complete trial was asked at its evaluations at steps 100 and 200, not at the budget's last step (300)
    assert calls == [0, 1, 1]


def test_the_env_step_budget_freezes_every_replica_at_that_step(tmp_path):
    """A run with a longer budget finds a step where an episode ends; a run whose budget is that step records
    exactly the first run's episodes up to it (that episode included: it ends at the budget's last step),
    and every replica's final networks are taken there."""
    import csv

    from boxpush.training.trainer import Trainer

    def run(budget: int, name: str):
        cfg = helpers.short_run_config(episodes=1000, env_steps=budget, checkpoint_every=100)
        trainer = Trainer(cfg, tmp_path / name, log=lambda m: None)
        result = trainer.run()
        with open(tmp_path / name / "episodes.csv") as f:
            return trainer, result, list(csv.DictReader(f))

    _, long_result, long_rows = run(300, "long")
    assert long_result["env_steps"] == 300
    budget = max(int(r["step"]) for r in long_rows if int(r["step"]) <= 290)  # an episode ended at this step
    trainer, result, rows = run(budget, "short")
    assert result["env_steps"] == budget == result["env_steps_budget"]
    assert trainer.final_step.tolist() == [budget] * 3
    assert rows == [r for r in long_rows if int(r["step"]) <= budget] and int(rows[-1]["step"]) == budget


def test_a_budget_shorter_than_the_epsilon_schedule_is_refused():
    with pytest.raises(ConfigError, match=r"train.env_steps \(150\) ends before ε is annealed"):
        helpers.short_run_config(env_steps=150)


@pytest.mark.slow
def test_two_objectives_record_the_steps_to_the_target_and_draw_a_pareto_front(tmp_path, monkeypatch):
    """objective=score_and_steps with target_score=0: every trial reaches it at its first evaluation (step 100)."""
    from hydra import compose, initialize_config_dir

    from boxpush.config import register
    from boxpush.design.entry import validate
    from boxpush.design.report import report
    from boxpush.design.search import Worker

    register()
    monkeypatch.chdir(tmp_path)
    extra = ["design.objective=score_and_steps", "design.pruner=none", "design.target_score=0.0"]
    with initialize_config_dir(config_dir=str(helpers.ROOT / "conf"), version_base="1.3"):
        cfg = compose("design_search", overrides=search_args("pareto", 2, TINY, *extra))
        Worker(validate(cfg).design, log=lambda m: None).run()
    study = load(tmp_path, "pareto")
    assert [d.name for d in study.directions] == ["MAXIMIZE", "MINIMIZE"]
    for t in study.get_trials():
        assert t.state == TrialState.COMPLETE and t.values[1] == 100 == t.user_attrs["steps_to_target"]
    report("outputs/design/pareto.db", log=lambda m: None)
    assert (tmp_path / "outputs/design/pareto/report/pareto.png").stat().st_size > 10_000


def test_an_interrupted_trial_whose_retry_was_lost_is_queued_once(tmp_path):
    """A worker stopped by a signal fails its trial; if it is killed before it queues the retry (loky stops a
    multirun's other workers when one exits), the next worker queues it, and only once."""
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}", study_name="s")
    trial = study.ask()
    trial.suggest_float("x", 0.0, 1.0)
    trial.set_user_attr("reason", "interrupted (exit 143); its retry resumes …")
    study.tell(trial, state=TrialState.FAIL)
    for _ in range(2):
        fail_stale_trials(study, stale_after_s=300, max_retries=2, log=lambda m: None)
    t0, t1 = study.get_trials()
    assert t1.state == TrialState.WAITING and t1.params == t0.params and t1.system_attrs["retry_history"] == [0]
