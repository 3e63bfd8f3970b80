"""hydra/launcher=slurm on a real single-node Slurm cluster (scripts/slurm_local.sh): a sweep equal to the
local one, a time limit and a pre-emption that both resume bit for bit, and a job with a bad configuration.

The cluster (slurmctld + slurmd + munged, Debian's slurm-wlm) is started once for this module under a
temporary folder and stopped by its pid files when the module ends, also when a test fails. Where the
packages cannot be installed (not root, no apt, no network) every test here is skipped with the reason.
docs/slurm.md says what this covers and what it cannot.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import helpers
import pytest

from boxpush.training.sweep import FIELDS

ROOT = helpers.ROOT
SCRIPT = ROOT / "scripts" / "slurm_local.sh"

pytest.importorskip("hydra_plugins.hydra_submitit_launcher")

# a small training: two replicas of a 2-agent team, no periodic evaluation
SMALL = [
    "experiment=quick",
    "env.n_agents=2",
    "train.n_seeds=2",
    "train.eval_every_steps=0",
    "train.final_eval_episodes=2",
    "train.progress=false",
    "train.log_every_steps=100",
]
# long enough to be interrupted 15-20 s in: 300 episodes (about 14,000 env steps) ran out before the
# time-limit signal on the fastest machine seen, taking 25 s with start-up, so 600 leave about twice that;
# no longer, because the test waits for this run twice (the job and its uninterrupted reference).
# Checkpoints only when stopped and at the end, so a resume at a step after 0 proves that the signal's own
# checkpoint was used.
LONG = [*SMALL, "train.episodes=600", "train.checkpoint_every_steps=0"]
# the pre-empted job: requeued 4 s after its training loop starts, so it need not be LONG (200 episodes
# took about 40 s of training on one core of an AVX2 EPYC beside other work)
REQUEUED = [*SMALL, "train.episodes=200", "train.checkpoint_every_steps=0"]
SLURM = [
    "hydra/launcher=slurm",
    "hydra.launcher.partition=debug",
    "hydra.launcher.cpus_per_task=1",
    "hydra.launcher.mem_gb=1",
]
# A guard against a hang, not a measure of speed: LONG beside its reference run takes minutes on a slow,
# loaded machine.
HANG_S = 1200
# Jobs get a time limit they never reach, so that only the interruption a test makes stops them: with
# timeout_min=5, the launcher's time-limit signal (signal_delay_s before the limit) came before a slow
# machine finished LONG and stopped the pre-empted job a second time.
NO_LIMIT = "hydra.launcher.timeout_min=60"


class Cluster:
    def __init__(self, folder: Path):
        self.folder = folder
        self.env = {
            **os.environ,
            "SLURM_CONF": str(folder / "slurm.conf"),
            "PATH": f"{folder / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}",
            "HYDRA_FULL_ERROR": "1",
        }

    def run(self, *cmd: str, check: bool = True) -> str:
        proc = subprocess.run(list(cmd), env=self.env, capture_output=True, text=True, timeout=60)
        if check and proc.returncode != 0:
            raise AssertionError(f"{' '.join(cmd)} failed: {proc.stderr}")
        return proc.stdout

    def jobs(self) -> list[tuple[str, str, str]]:
        """(job id, state, reason) of every job slurmctld knows, array tasks as 12_0."""
        out = self.run("squeue", "-h", "-t", "all", "-o", "%i|%T|%r")
        return [tuple(line.split("|")) for line in out.splitlines() if line.strip()]

    def train(self, *args: str, sweep: Path | None = None, wait: bool = True, timeout: float = HANG_S, **kw):
        return self.launch("train.py", *args, sweep=sweep, wait=wait, timeout=timeout, **kw)

    def launch(self, script, *args: str, sweep=None, wait=True, timeout=HANG_S, cwd=ROOT):
        cmd = ["nice", "-n", "5", sys.executable, str(script), *args]
        if sweep is not None:
            cmd.append(f"hydra.sweep.dir={sweep}")
        log = open(sweep.parent / f"{sweep.name}.launcher.log" if sweep else self.folder / "launcher.log", "w")
        proc = subprocess.Popen(cmd, cwd=cwd, env=self.env, stdout=log, stderr=subprocess.STDOUT, text=True)
        proc.log_path = log.name
        if wait:
            finish(proc, timeout)
        return proc


def finish(proc: subprocess.Popen, timeout: float) -> subprocess.Popen:
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        raise AssertionError(f"{proc.args} still running after {timeout} s:\n{tail(proc)}") from None
    return proc


def tail(proc: subprocess.Popen, n: int = 4000) -> str:
    text = Path(proc.log_path).read_text(errors="replace")
    return "\n".join(ln for ln in text.splitlines() if "sacct" not in ln and "accounting storage" not in ln)[-n:]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    folder = tmp_path_factory.mktemp("slurm")
    t0 = time.perf_counter()
    proc = subprocess.run(["bash", str(SCRIPT), "start", str(folder)], capture_output=True, text=True, timeout=1200)
    if proc.returncode == 3:  # the packages are missing and cannot be installed here
        reason = (proc.stderr.strip().splitlines() or ["slurm-wlm/munge missing"])[-1]
        print(f"\ntests/test_slurm.py skipped: {reason}")
        pytest.skip(f"no Slurm cluster: {reason}")
    assert proc.returncode == 0, f"slurm_local.sh start failed:\n{proc.stderr}"
    print(f"\n{proc.stderr.strip()} ({time.perf_counter() - t0:.1f} s, packages included)")
    c = Cluster(folder)
    try:
        yield c
    finally:
        stop = subprocess.run(["bash", str(SCRIPT), "stop", str(folder)], capture_output=True, text=True, timeout=120)
        print(stop.stderr.strip())


def assert_same_run(job: Path, reference: Path) -> None:
    helpers.assert_same_run(reference, job)
    ra, rb = (json.loads((d / "result.json").read_text()) for d in (job, reference))
    for key in ("final_score_mean", "final_score_se", "final_scores", "final_success_mean", "env_steps"):
        assert ra[key] == rb[key], key


def job_logs(sweep: Path) -> str:
    """Every line the jobs printed, all attempts (submitit's logs are opened in append mode)."""
    return "\n".join(p.read_text(errors="replace") for p in sorted(sweep.glob(".submitit/*/*_log.*")))


class References:
    """The uninterrupted runs that the interrupted jobs must equal, one per list of overrides, each started
    in the background once (:meth:`start`) and waited for when compared (a call)."""

    def __init__(self, folder: Path):
        self.folder, self.procs = folder, {}

    def start(self, args: list[str]) -> None:
        key = tuple(args)
        if key in self.procs:
            return
        run = self.folder / f"run{len(self.procs)}"
        run.mkdir(parents=True)
        log = open(run / "train.log", "w")
        proc = subprocess.Popen(
            [sys.executable, "train.py", *args, f"hydra.run.dir={run}"],
            cwd=ROOT,
            stdout=log,
            stderr=subprocess.STDOUT,
            text=True,
        )
        proc.log_path, proc.run_dir = log.name, run
        self.procs[key] = proc

    def __call__(self, args: list[str]) -> Path:
        self.start(args)
        proc = self.procs[tuple(args)]
        finish(proc, HANG_S)
        assert proc.returncode == 0, tail(proc)
        return proc.run_dir

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.fixture(scope="module")
def reference(cluster, tmp_path_factory):
    refs = References(tmp_path_factory.mktemp("reference"))
    yield refs
    refs.stop()


def test_time_limit_signals_checkpoints_requeues_and_resumes_bit_for_bit(cluster, reference, tmp_path):
    """timeout_min=1 with USR2 40 s before the limit: the job is signalled about 15 s in, saves, is requeued by
    submitit (scontrol requeue from inside the job), starts again after Slurm's requeue delay and finishes.
    Once requeued, its limit is raised to an hour, so that the next attempt runs to the end instead of
    being signalled again at 15 s (which works too, but makes the test's length depend on the machine's
    speed). The uninterrupted reference run starts once the job is requeued: beside it from the start, it
    slowed the job's start-up towards the signal and took twice as long itself."""
    sweep = tmp_path / "sweep"
    t0 = time.perf_counter()
    proc = cluster.train(
        "-m", *SLURM, "hydra.launcher.timeout_min=1", "hydra.launcher.signal_delay_s=40", *LONG, sweep=sweep, wait=False
    )
    try:
        while "Requeued job" not in job_logs(sweep):
            assert proc.poll() is None and time.perf_counter() - t0 < HANG_S, (
                f"never requeued:\n{job_logs(sweep)[-3000:]}"
            )
            time.sleep(0.5)
        ours = next(p.name for p in (sweep / ".submitit").iterdir() if p.name.isdigit())
        cluster.run("scontrol", "update", f"jobid={ours}", "TimeLimit=60")
        reference.start(LONG)
        finish(proc, HANG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, tail(proc)
    job = sweep / "n2_s0_full_j0"
    logs = job_logs(sweep)
    stops = re.findall(r"boxpush: stopped by SIGUSR2 at env step ([\d,]+)", logs)
    resumes = re.findall(r"resumed from \S+ at env step ([\d,]+)", logs)
    assert stops, f"the job was never signalled (ran {wall:.0f} s):\n{logs[-3000:]}"
    assert "Job has timed out" in logs and "Requeued job" in logs, logs[-3000:]  # submitit's own lines
    assert len(stops) == 1 and resumes == stops, (stops, resumes)  # resumed from the signal's checkpoint
    assert_same_run(job, reference(LONG))
    stamp = r"submitit INFO \((\S+ \S+)\) - "
    requeued = re.findall(stamp + "Requeued job", logs)
    started = re.findall(stamp + "Starting with", logs)
    t = lambda x: time.mktime(time.strptime(x.split(",")[0], "%Y-%m-%d %H:%M:%S")) + int(x.split(",")[1]) / 1000
    delays = [f"{t(b) - t(a):.1f} s" for a, b in zip(requeued, started[1:])]
    print(
        f"\ntime limit: {len(stops)} requeue(s) at env steps {stops}, started again after {delays}; "
        f"launcher wall {wall:.1f} s"
    )


def test_preemption_by_scontrol_requeue_resumes_bit_for_bit(cluster, reference, sweep_with_a_bad_job, tmp_path):
    """scontrol requeue (what pre-emption does): SIGTERM, the trainer saves and exits, Slurm starts the job
    again and train.py resumes from the checkpoint in the job's folder."""
    sweep = tmp_path / "sweep"
    t0 = time.perf_counter()
    reference.start(REQUEUED)
    proc = cluster.train("-m", *SLURM, NO_LIMIT, *REQUEUED, sweep=sweep, wait=False)
    try:
        deadline = time.time() + HANG_S
        while "team size n=" not in job_logs(sweep):  # the training loop is about to start
            assert proc.poll() is None and time.time() < deadline, tail(proc)
            time.sleep(0.5)
        time.sleep(4)
        ours = next(p.name for p in (sweep / ".submitit").iterdir() if p.name.isdigit())  # its Slurm job id
        running = [j for j, state, _ in cluster.jobs() if state == "RUNNING" and j.split("_")[0] == ours]
        assert len(running) == 1, cluster.jobs()
        cluster.run("scontrol", "requeue", running[0])
        t_requeue = time.perf_counter()
        restarted, seen = None, set()
        while restarted is None:  # a requeued job waits in PENDING (BeginTime) for Slurm's requeue delay
            state = {j: (s, r) for j, s, r in cluster.jobs()}.get(running[0], ("?", "?"))
            seen.add(state)
            if state[0] == "RUNNING" and any(s == "PENDING" for s, _ in seen):
                restarted = time.perf_counter() - t_requeue
            assert proc.poll() is None and time.time() < deadline, (seen, tail(proc))
            time.sleep(0.25)
        sweep_with_a_bad_job.start()  # on the other core while this job finishes
        finish(proc, HANG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, tail(proc)
    logs = job_logs(sweep)
    stops = re.findall(r"boxpush: stopped by SIGTERM at env step ([\d,]+)", logs)
    resumes = re.findall(r"resumed from \S+ at env step ([\d,]+)", logs)
    assert len(stops) == 1 and resumes == stops, (stops, resumes, logs[-3000:])
    assert_same_run(sweep / "n2_s0_full_j0", reference(REQUEUED))
    print(
        f"\npre-emption: stopped at env step {stops[0]}, states {sorted(seen)}, running again {restarted:.1f} s after "
        f"scontrol requeue; "
        f"launcher wall {wall:.1f} s"
    )


RESULT_FIELDS = tuple(f for f in FIELDS if f not in ("job", "reason", "networks"))  # what must equal the local sweep


def test_four_job_sweep_through_slurm_equals_the_local_sweep(cluster, tmp_path):
    args = [
        *SMALL,
        "train.episodes=6",
        "train.checkpoint_every_steps=50",
        "env.n_agents=1,2",
        "reward=full,no_rotation",
    ]
    t0 = time.perf_counter()  # both at once: the launchers mostly wait, and 2 + 2 jobs fill the 2 cores
    procs = {
        "slurm": cluster.train("-m", *SLURM, NO_LIMIT, *args, sweep=tmp_path / "slurm", wait=False),
        "local": cluster.train("-m", "hydra/launcher=local", *args, sweep=tmp_path / "local", wait=False),
    }
    walls = {}
    while len(walls) < 2:
        for name, proc in procs.items():
            if name not in walls and proc.poll() is not None:
                walls[name] = time.perf_counter() - t0
        if time.perf_counter() - t0 > HANG_S:
            for proc in procs.values():
                proc.kill()
            raise AssertionError(
                f"sweeps still running after {HANG_S} s:\n{tail(procs['slurm'])}\n{tail(procs['local'])}"
            )
        time.sleep(0.2)
    for proc in procs.values():
        assert proc.returncode == 0, tail(proc)
    rows = {}
    for name in ("slurm", "local"):
        summary = json.loads((tmp_path / name / "summary.json").read_text())["jobs"]
        assert len(summary) == 4 and all(r["status"] == "finished" for r in summary), summary
        rows[name] = {r["job"]: r for r in summary}
        for r in summary:  # the networks named are this sweep's own
            assert Path(r["networks"]) == (tmp_path / name / r["job"] / "final_networks.pt").resolve()
    assert (
        rows["slurm"].keys()
        == rows["local"].keys()
        == {"n1_s0_full_j0", "n1_s0_no_rotation_j1", "n2_s0_full_j2", "n2_s0_no_rotation_j3"}
    )
    for job, r in rows["slurm"].items():
        for key in RESULT_FIELDS:
            assert r[key] == rows["local"][job][key], (job, key)
    csvs = [(tmp_path / name / "summary.csv").read_text().splitlines() for name in ("slurm", "local")]
    strip = lambda lines: [ln.rsplit(",", 1)[0] for ln in lines]  # the last column: the networks' path
    assert strip(csvs[0]) == strip(csvs[1])
    print(
        f"\n4-job sweeps side by side: slurm {walls['slurm']:.1f} s, local (joblib, 2 at once) {walls['local']:.1f} s"
    )


class BackgroundSweep:
    """Three jobs, the middle one with a configuration that fails validation (batch larger than the memory).
    The pre-emption test starts it once its own job runs again, so that this sweep's waits (submitit's
    polling, 15 s for the failed job's missing result) overlap with that test; ``wait()`` starts it if
    nothing did and returns (sweep folder, launcher process)."""

    def __init__(self, cluster: Cluster, sweep: Path):
        self.cluster, self.sweep, self.proc = cluster, sweep, None

    def start(self) -> None:
        if self.proc is None:
            self.t0 = time.perf_counter()
            self.proc = self.cluster.train(
                "-m",
                *SLURM,
                NO_LIMIT,
                *SMALL,
                "train.episodes=6",
                "algo.batch_size=16,5000,32",
                sweep=self.sweep,
                wait=False,
            )

    def wait(self):
        self.start()
        if not hasattr(self.proc, "wall"):
            finish(self.proc, HANG_S)
            self.proc.wall = time.perf_counter() - self.t0
            subprocess.run(
                [sys.executable, "-m", "boxpush.training.sweep", str(self.sweep)],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=60,
            )  # the summary, also where the multirun wrote none
        return self.sweep, self.proc


@pytest.fixture(scope="module")
def sweep_with_a_bad_job(cluster, tmp_path_factory):
    bg = BackgroundSweep(cluster, tmp_path_factory.mktemp("bad") / "sweep")
    yield bg
    if bg.proc is not None and bg.proc.poll() is None:
        bg.proc.kill()
        bg.proc.wait()


def test_a_bad_job_fails_alone_and_the_others_finish(sweep_with_a_bad_job):
    sweep, proc = sweep_with_a_bad_job.wait()
    rows = {r["job"]: r for r in json.loads((sweep / "summary.json").read_text())["jobs"]}
    assert {j: r["status"] for j, r in rows.items()} == {
        "n2_s0_full_j0": "finished",
        "n2_s0_full_j1": "failed",
        "n2_s0_full_j2": "finished",
    }, rows
    message = "algo.batch_size (5000) must not exceed algo.buffer_size (1000)"
    assert message in job_logs(sweep)  # the job's own one-line error, in its Slurm log
    assert message in tail(proc, 100_000)  # and named by the launcher
    print(f"\nsweep with a bad job: exit {proc.returncode} after {proc.wall:.1f} s")


def test_the_sweep_summary_names_the_bad_job_and_its_reason(sweep_with_a_bad_job):
    sweep, proc = sweep_with_a_bad_job.wait()
    assert proc.returncode == 1, "the multirun reports the failed job after writing the summary"
    rows = {r["job"]: r for r in json.loads((sweep / "summary.json").read_text())["jobs"]}
    reason = rows["n2_s0_full_j1"]["reason"]
    assert "algo.batch_size (5000) must not exceed algo.buffer_size (1000)" in reason
    assert "\n" not in reason


def test_two_design_workers_share_one_journal_study_on_slurm_and_a_signalled_trial_resumes(cluster, tmp_path):
    """design.py -m worker=0,1 with the Slurm launcher: two array tasks, one journal file (the storage for a
    shared file system), four trials between them, each run once, in its own folder.

    One task gets SIGUSR2, what Slurm sends before a time limit, while a trial trains: the trainer
    checkpoints, the trial is failed and queued again, submitit requeues the task, and the retry (whichever
    worker takes it) resumes the trial's folder from that checkpoint and finishes it. The signal is sent with
    ``scancel --signal=USR2`` once the trial has written its first checkpoint, so that it lands inside a
    trial on any machine; a real limit's signal comes at a fixed time, wherever the worker is (train.py's
    time-limit test above takes that path; submitit reads this one as a pre-emption, its limit being far)."""
    import optuna
    from optuna.storages import RetryHeartbeatStaleTrialCallback
    from optuna.storages.journal import JournalFileBackend

    from boxpush.design.search import INTERRUPTED

    work, sweep = tmp_path / "work", tmp_path / "sweep"
    work.mkdir()
    steps = 1000  # 900 env steps after the first checkpoint: a few seconds even on a fast machine
    trial = [o for o in helpers.TINY_TRIAL if not o.startswith("train.env_steps")] + [f"train.env_steps={steps}"]
    # no pruning: a pruned trial would be neither complete nor the signalled one
    args = helpers.design_args("slurm", 4, trial, "design.storage=journal", "design.baseline={}", "design.pruner=none")
    proc = cluster.launch(
        helpers.DESIGN, "-m", "worker=0,1", *SLURM, NO_LIMIT, *args, sweep=sweep, cwd=work, wait=False
    )
    trials_dir = work / "outputs/design/slurm/trials"
    try:
        deadline = time.time() + HANG_S
        while not list(trials_dir.glob("*/checkpoint.pt")):  # a trial's training loop is under way
            assert proc.poll() is None and time.time() < deadline, tail(proc)
            time.sleep(0.1)
        (folder,) = [p.parent for p in trials_dir.glob("*/checkpoint.pt")][:1]
        # the array task training it: the one whose worker took that trial (the folder is its number)
        took = f"design: trial {int(folder.name)}, worker "
        (log,) = [p for p in sweep.glob(".submitit/*/*_log.out") if took in p.read_text()]
        task = log.parent.name  # <array job id>_<task id>
        cluster.run("scancel", "--signal=USR2", task)
        finish(proc, HANG_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, tail(proc)
    logs = job_logs(sweep)
    assert "worker 0 (" in logs and "worker 1 (" in logs, "both array tasks joined the study"
    assert "Requeued job" in logs, logs[-3000:]  # submitit's own line
    trial_log = (folder / "train.log").read_text()  # (a trial's trainer writes to its folder, not the job's log)
    stops = re.findall(r"boxpush: stopped by SIGUSR2 at env step ([\d,]+)", trial_log)
    resumes = re.findall(r"resumed from \S+ at env step ([\d,]+)", trial_log)
    assert len(stops) == 1 and resumes == stops and stops[0] != "0", (stops, resumes, trial_log[-3000:])
    storage = optuna.storages.JournalStorage(JournalFileBackend(str(work / "outputs/design/slurm.journal")))
    trials = optuna.load_study(study_name="slurm", storage=storage).get_trials()
    State = optuna.trial.TrialState
    (failed,) = [t for t in trials if t.state == State.FAIL]
    assert INTERRUPTED in failed.user_attrs["reason"] and "queued again" in failed.user_attrs["reason"]
    done = [t for t in trials if t.state == State.COMPLETE]
    # four, or five where both tasks found the study one short at the same moment; nothing left running
    assert len(done) in (4, 5) and len(done) + 1 == len(trials), [t.state for t in trials]
    (retry,) = [t for t in done if failed.number in RetryHeartbeatStaleTrialCallback.retry_history(t)]
    assert retry.user_attrs["run_dir"] == failed.user_attrs["run_dir"] and retry.params == failed.params
    assert json.loads((work / retry.user_attrs["run_dir"] / "result.json").read_text())["env_steps"] == steps
    folders = [work / t.user_attrs["run_dir"] for t in done]
    assert len(set(folders)) == len(done) and all((f / "result.json").exists() for f in folders)
