"""A design-search worker: open (or create) the study, then ask, train and tell trials until the study has
``design.trials`` finished ones. Several workers (``design.py -m worker=0,1``, locally or on Slurm) share one
study through its storage; each trial number is run by one worker only (Optuna's storage hands it out)."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import asdict
from pathlib import Path

from optuna.exceptions import ExperimentalWarning

from ..errors import BoxpushError, ConfigError
from .schema import DesignConfig
from .storage import (
    INTERRUPTED,
    Heartbeat,
    fail_stale_trials,
    open_storage,
    requeue,
    signals_held,
    study_dir,
    worker_id,
)
from .trial import (
    TRIAL_LOG,
    TRIALS,
    EvaluationLog,
    check_space,
    final_value,
    run_config,
    suggest,
    trial_name,
    write_hydra_files,
)

# RetryHeartbeatStaleTrialCallback.retry_history is marked experimental (since Optuna 3.0): once per trial
warnings.filterwarnings("ignore", category=ExperimentalWarning)

# what makes two searches the same study: a worker with another of these is refused (trials may change)
IDENTITY = ("objective", "target_score", "train_overrides", "params", "seed")


def directions(design: DesignConfig) -> list[str]:
    return ["maximize"] if design.objective == "score" else ["maximize", "minimize"]


def make_sampler(design: DesignConfig, worker: int, n_seen: int):
    import optuna

    # each worker, and each start of one, draws its own random stream: two workers with one seed would
    # propose the same first trials
    seed = (design.seed + 7919 * worker + 104_729 * n_seen) % 2**32
    if design.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    # constant_liar: a running trial counts as a poor result, so that parallel workers do not crowd one region
    return optuna.samplers.TPESampler(
        seed=seed, n_startup_trials=design.startup_trials, multivariate=True, constant_liar=True
    )


def make_pruner(design: DesignConfig):
    import optuna

    if design.pruner == "none":
        return optuna.pruners.NopPruner()
    return optuna.pruners.MedianPruner(
        n_startup_trials=design.pruner_startup_trials, n_warmup_steps=design.pruner_warmup_steps
    )


def identity(design: DesignConfig) -> dict:
    d = asdict(design)
    return {k: d[k] for k in IDENTITY}


def open_study(design: DesignConfig, worker: int, create: bool = True):
    import optuna

    storage = open_storage(design.storage, design.study, create=create)
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the worker prints its own line per trial
    try:
        study = optuna.load_study(study_name=design.study, storage=storage)
        seen = len(study.get_trials(deepcopy=False))
    except KeyError:
        if not create:
            raise ConfigError(f"no study named {design.study!r} in {design.storage}") from None
        seen = 0
    study = optuna.create_study(
        storage=storage,
        study_name=design.study,
        directions=directions(design),
        sampler=make_sampler(design, worker, seen),
        pruner=make_pruner(design),
        load_if_exists=True,
    )
    mine, saved = identity(design), study.user_attrs.get("design")
    if saved is None:
        study.set_user_attr("design", mine)
        if design.baseline:  # the reference design as the study's first trial (a new study only)
            study.set_user_attr("baseline", dict(design.baseline))
            study.enqueue_trial(dict(design.baseline), user_attrs={"note": "baseline"})
    elif saved != mine:
        diffs = [k for k in IDENTITY if saved.get(k) != mine.get(k)]
        raise ConfigError(
            f"the study {design.study!r} in {design.storage} was started with another {', '.join(diffs)}; resume "
            "it with its own design or choose a new design.study"
        )
    return study


def retry_root(study, trial) -> int:
    """The number of the trial a re-queued trial repeats (its own number if it is not a retry)."""
    from optuna.storages import RetryHeartbeatStaleTrialCallback

    history = RetryHeartbeatStaleTrialCallback.retry_history(study._storage.get_trial(trial._trial_id))
    return history[0] if history else trial.number


def tally(study) -> dict:
    """Trials by what they mean for the count: done (complete, pruned, or failed for good), running, waiting."""
    from optuna.storages import RetryHeartbeatStaleTrialCallback
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    retried = {n for t in trials for n in RetryHeartbeatStaleTrialCallback.retry_history(t)}
    c = {"complete": 0, "pruned": 0, "failed": 0, "running": 0, "waiting": 0}
    for t in trials:
        if t.state == TrialState.COMPLETE:
            c["complete"] += 1
        elif t.state == TrialState.PRUNED:
            c["pruned"] += 1
        elif t.state == TrialState.FAIL and t.number not in retried:
            c["failed"] += 1
        elif t.state == TrialState.RUNNING:
            c["running"] += 1
        elif t.state == TrialState.WAITING:
            c["waiting"] += 1
    c["done"] = c["complete"] + c["pruned"] + c["failed"]
    return c


def remove_checkpoints(run_dir: Path) -> None:
    from ..training import checkpoint as ckpt

    for name in (ckpt.CHECKPOINT, ckpt.PREVIOUS):
        (run_dir / name).unlink(missing_ok=True)


class WorkerStopped(Exception):
    """This machine cannot run trials now (memory, disk): the trial is queued again and this worker stops."""


def describe(values: dict) -> str:
    return " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items())


class Worker:
    def __init__(self, design: DesignConfig, worker: int = 0, log=print):
        self.design, self.worker, self.log = design, worker, log
        self.me = worker_id()

    def run(self) -> dict:
        """Validate everything, then run trials until the study is complete; returns the final tally."""
        import optuna

        design = self.design
        check_space(design)  # before anything is written: keys, ranges, the budget
        study = open_study(design, self.worker)
        folder = study_dir(design.study) / TRIALS
        folder.mkdir(parents=True, exist_ok=True)
        self.log(
            f"design: study {design.study!r} in {design.storage} ({', '.join(directions(design))} "
            f"{design.objective}); worker {self.worker} ({self.me}); trial folders in {folder}"
        )
        while True:
            fail_stale_trials(study, design.stale_after_s, design.max_retries, log=self.log)
            c = tally(study)
            if c["waiting"] == 0 and c["done"] + c["running"] >= design.trials:
                break
            trial = study.ask()
            try:
                self.run_trial(study, trial, folder)
            except optuna.exceptions.UpdateFinishedTrialError:  # (while it was being set up)
                self.log(f"design: trial {trial.number} was failed by another worker meanwhile; this one goes on")
        c = tally(study)
        self.log(
            f"design: worker {self.worker} done: {c['complete']} complete, {c['pruned']} pruned, {c['failed']} failed, "
            f"{c['running']} still running elsewhere (of design.trials={design.trials})"
        )
        self.log_best(study)
        return c

    def log_best(self, study) -> None:
        from optuna.trial import TrialState

        done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if not done:
            return
        if len(study.directions) == 1:
            best = study.best_trial
            self.log(f"design: best so far: trial {best.number}, score {best.value:.1f}: {describe(best.params)}")
        else:
            self.log(f"design: Pareto front: trials {', '.join(str(t.number) for t in study.best_trials)}")

    def run_trial(self, study, trial, folder: Path) -> None:
        import optuna

        from ..training.checkpoint import RunLocked, no_space
        from ..training.resources import ResourceError
        from ..training.trainer import Trainer

        design, single = self.design, self.design.objective == "score"
        trial.set_user_attr("worker", self.me)  # first: a worker killed from here on is recognised as gone
        root = retry_root(study, trial)
        values = {k: suggest(trial, k, spec) for k, spec in design.params.items()}
        seed = design.seed + root  # a retry keeps its trial's seed and folder: it resumes the same run
        run_dir = folder / f"{root:04d}"
        t0 = time.perf_counter()
        for key, value in {"run_dir": str(run_dir), "seed": seed, "reason": None}.items():  # (a retry's is old)
            trial.set_user_attr(key, value)

        def fail(reason: str, retry: bool) -> None:
            with signals_held():  # a second signal here (loky stops a multirun's other workers) would lose the retry
                queued = False
                if retry:  # queued before the FAIL: killed in between, the trial stays RUNNING and is found stale
                    queued = requeue(study, study._storage.get_trial(trial._trial_id), design.max_retries)
                    reason += "; queued again" if queued else f"; not queued again (retried {design.max_retries} times)"
                trial.set_user_attr("reason", reason)
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
            self.log(f"design: trial {trial.number} failed: {reason}")

        def fail_and_reraise(reason: str, retry: bool) -> None:
            """Fail the trial, then let the exception being handled (a stop, a bug) go on, whatever fail() meets."""
            try:
                fail(reason, retry)
            except Exception as exc:  # e.g. the trial was failed by another worker meanwhile
                self.log(f"design: trial {trial.number} could not be marked failed: {exc}")

        try:
            run_cfg, cfg, overrides, choices = run_config(design, values, seed, trial_name(design.study, root))
        except ConfigError as exc:  # a combination of values no run accepts: a failed trial, not a stop
            fail(f"bad configuration: {exc}", retry=False)
            return
        budget = run_cfg.train.env_steps or run_cfg.train.episodes
        trial.set_user_attr("budget", f"{budget} {'env steps' if run_cfg.train.env_steps else 'episodes'}")
        trial.set_user_attr("overrides", overrides)
        evals = None  # the trial folder's evaluations, read once the trainer has found its checkpoint

        last = run_cfg.train.env_steps  # the evaluation at the budget's last step: the trial is done, never pruned
        # a retry inherits its failed trial's reports; it evaluates one of those steps again when it retrains
        # from an earlier point (its folder lost with another machine, or a report after the last checkpoint).
        # Optuna keeps a step's first report and warns at a second, so that step is not reported again
        reported = set(study._storage.get_trial(trial._trial_id).intermediate_values)

        def on_evaluation(step: int, score: float) -> None:
            evals.add(step, score)
            if single:
                if step not in reported:
                    trial.report(score, step)
                    reported.add(step)
                if step != last and trial.should_prune():
                    trial.set_user_attr("pruned_at_step", step)
                    raise optuna.TrialPruned(f"score {score:.1f} at env step {step:,}")

        retry = f" (retry of trial {root})" if root != trial.number else ""
        self.log(f"design: trial {trial.number}{retry}, worker {self.worker}: {describe(values)}")
        with Heartbeat(study, trial._trial_id, design.heartbeat_s):
            try:
                run_dir.mkdir(parents=True, exist_ok=True)
                write_hydra_files(run_dir, cfg, overrides)
                with open(run_dir / TRIAL_LOG, "a") as trial_log:
                    say = lambda m: print(m, file=trial_log, flush=True)  # noqa: E731
                    meta = {
                        "choices": choices,
                        "overrides": overrides,
                        "design": {"study": design.study, "trial": root},
                    }
                    trainer = Trainer(run_cfg, run_dir, log=say, meta=meta, on_evaluation=on_evaluation)
                    evals = EvaluationLog(run_dir)
                    if trainer.finished_result is None:  # (a finished folder keeps its evaluations)
                        evals.keep_until(trainer.step)  # a resumed run makes the later evaluations again
                    result = trainer.run()
                score = final_value(result)  # a non-finite score: a failed trial (ConfigError)
            except optuna.TrialPruned as exc:
                study.tell(trial, state=optuna.trial.TrialState.PRUNED)
                if not design.keep_checkpoints:
                    remove_checkpoints(run_dir)
                self.log(f"design: trial {trial.number} pruned: {exc} ({time.perf_counter() - t0:.0f} s)")
                return
            except optuna.exceptions.UpdateFinishedTrialError:
                # another worker took this trial for stale (no heartbeat for design.stale_after_s) and failed it
                self.log(f"design: trial {trial.number} was failed by another worker meanwhile; this one goes on")
                return
            except RunLocked as exc:  # another process trains this folder: its retry may find it finished
                fail(str(exc), retry=True)
                return
            except ResourceError as exc:  # this machine, not the trial: queue it again and stop this worker
                fail(str(exc), retry=True)
                raise WorkerStopped(str(exc)) from None
            except OSError as exc:
                if not no_space(exc):
                    fail_and_reraise(f"{type(exc).__name__}: {exc}", retry=False)
                    raise
                fail(f"no space left on device in {run_dir}", retry=True)
                raise WorkerStopped(f"no space left on device in {run_dir}; the trial is queued again") from None
            except BoxpushError as exc:  # the trial's own (a diverged loss, a refused or damaged run folder)
                fail(str(exc), retry=False)
                return
            except (SystemExit, KeyboardInterrupt) as exc:  # a stop signal: the trainer wrote a checkpoint
                code = exc.code if isinstance(exc, SystemExit) else 130
                fail_and_reraise(f"{INTERRUPTED} (exit {code}); its retry resumes {run_dir} from the checkpoint", True)
                raise
            except BaseException as exc:  # a bug: the trial fails, the worker stops with the traceback
                fail_and_reraise(f"{type(exc).__name__}: {exc}", retry=False)
                raise
        try:
            trial.set_user_attr("final_scores", result["final_scores"])
            trial.set_user_attr("env_steps", result["env_steps"])
            if single:
                study.tell(trial, score)
                told = f"score {score:.1f}"
            else:
                steps = evals.steps_to(design.target_score, budget if run_cfg.train.env_steps else result["env_steps"])
                trial.set_user_attr("steps_to_target", steps)
                study.tell(trial, [score, steps])
                told = f"score {score:.1f}, env steps to {design.target_score:g}: {steps:,}"
        except (optuna.exceptions.UpdateFinishedTrialError, ValueError, RuntimeError) as exc:
            self.log(
                f"design: trial {trial.number} was finished by another worker meanwhile ({exc}); its result "
                f"stays in {run_dir}"
            )
            return
        se = result.get("final_score_se")
        spread = f" ± {se:.1f}" if se is not None and math.isfinite(se) else ""
        if not design.keep_checkpoints:
            remove_checkpoints(run_dir)
        self.log(f"design: trial {trial.number} done: {told}{spread} ({time.perf_counter() - t0:.0f} s)")
