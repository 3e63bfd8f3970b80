"""Shared test helpers (importable because pytest puts tests/ on sys.path: the folder has no __init__.py)."""

import atexit
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from script_server import ScriptServer

from boxpush.config import RunConfig, TrainConfig
from boxpush.env import BoxPushEnv, EnvConfig, RewardConfig, task_preset
from boxpush.learners.registry import make_learners
from boxpush.learners.schema import IQLConfig

ROOT = Path(__file__).resolve().parents[1]  # the repository: where train.py, evaluate.py, plot.py and conf/ are


def script_env(env: dict | None = None) -> dict:
    """A script run's environment: this process's with ``env``'s variables added or replaced, and
    HYDRA_FULL_ERROR cleared, so that errors are boxpush's one line, not Hydra's traceback."""
    return {**os.environ, "HYDRA_FULL_ERROR": "0", **(env or {})}


SCRIPTS = ScriptServer(script_env())  # serves the runs whose environment is this one, as the suite starts
atexit.register(SCRIPTS.close)


def run_script(
    script: str, *args, timeout: float = 300, cwd=ROOT, env: dict | None = None
) -> subprocess.CompletedProcess:
    """``python <script> <args>`` as a user runs it from ``cwd`` (``script`` relative to it), output
    captured: a child of the test process's script server (tests/script_server.py), or a fresh interpreter
    where the environment differs from the server's (``env`` adds to or replaces variables of ``os.environ``)."""
    env, argv = script_env(env), [str(script), *map(str, args)]
    if SCRIPTS.serves(env):
        return SCRIPTS.run(argv, cwd=cwd, env=env, timeout=timeout)
    return subprocess.run(
        [sys.executable, *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def train(*overrides, timeout: float = 600, check: bool = True, env: dict | None = None) -> subprocess.CompletedProcess:
    """``python train.py <overrides>`` (``run_script``); with ``check``, a failed run raises with the end of its
    output. ``timeout`` guards against a hang; it is no measure of speed."""
    proc = run_script("train.py", *overrides, timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"train.py failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
    return proc


def run_outcome(run_dir: Path) -> tuple[dict, str]:
    """A finished run's final parameters and its episodes.csv: what an interrupted run must end with too."""
    final = torch.load(Path(run_dir) / "final_networks.pt", weights_only=True)
    return final["params"], (Path(run_dir) / "episodes.csv").read_text()


def assert_same_run(a: Path, b: Path) -> None:
    """The two runs ended with identical parameters (bit for bit) and identical episode records."""
    (pa, ra), (pb, rb) = run_outcome(a), run_outcome(b)
    assert pa.keys() == pb.keys()
    for name in pa:
        assert torch.equal(pa[name], pb[name]), f"{b}: {name} differs from {a}"
    assert ra == rb, f"{b}: episodes.csv differs from {a}'s"


def filled_learners(cfg, group_shape, obs_size, steps=60, seed=0):
    """Learners of ``cfg``'s algorithm for ``group_shape = (S, n)`` after ``steps`` env steps of ε-greedy play
    stored in their memory (seeded: the same call gives the same learners)."""
    torch.manual_seed(seed)
    S, n = group_shape
    env = BoxPushEnv(batch_size=S, n_agents=n, seed=seed)
    learners = make_learners(cfg, (S, n), obs_size)
    td = env.reset()
    for _ in range(steps):
        learners.act(td)
        out, td = env.step_and_maybe_reset(td)
        learners.observe(out)
    return learners


# the overrides of a sweep's jobs that train for seconds: a few episodes, no periodic evaluation
TINY_SWEEP = [
    "train.n_seeds=2",
    "train.episodes=4",
    "algo.eps_steps=100",
    "train.eval_every_steps=0",
    "train.final_eval_episodes=2",
    "train.progress=false",
]


# a design search whose trials take seconds: 2 agents, 2 replicas, a 300-step budget, evaluations and
# checkpoints every 100 steps (tests/test_design.py, tests/test_slurm.py)
DESIGN = ROOT / "design.py"
TINY_TRIAL = [
    "env.n_agents=2",
    "train.n_seeds=2",
    "train.env_steps=300",
    "train.episodes=100000",
    "algo.eps_steps=100",
    "train.eval_every_steps=100",
    "train.checkpoint_every_steps=100",
    "train.final_eval_episodes=2",
]


def design_args(study: str, trials: int, train=TINY_TRIAL, *extra: str) -> list[str]:
    """design.py overrides of a study of ``trials`` trials, each a train.py run with ``train``'s overrides."""
    quoted = ",".join(f"'{o}'" for o in train)
    return [
        f"design.study={study}",
        f"design.trials={trials}",
        f"design.train_overrides=[{quoted}]",
        "design.pruner_warmup_steps=0",  # (the preset's 8,000 is beyond these budgets, which validation refuses)
        *extra,
    ]


def short_run_config(
    n_agents=2, max_steps=20, reward: RewardConfig | None = None, episodes=12, checkpoint_every=20, seeds=3, **train
) -> RunConfig:
    """A run of short episodes near a wall, so that replicas finish (and retire) at different steps within
    a few hundred env steps, with frequent checkpoints."""
    return RunConfig(
        EnvConfig(n_agents=n_agents, max_steps=max_steps),
        task_preset("t").updated({"start.position": [110.0, 400.0]}),
        reward or RewardConfig(),
        IQLConfig(eps_steps=200, target_update_steps=20),
        TrainConfig(
            n_seeds=seeds,
            episodes=episodes,
            eval_every_steps=0,
            final_eval_episodes=2,
            log_every_steps=50,
            checkpoint_every_steps=checkpoint_every,
            progress=False,
            **train,
        ),
    )


class Killed(Exception):
    pass


def run_until_checkpoints(run_dir: Path, k: int, cfg: RunConfig):
    """A run that dies (as by SIGKILL: nothing after it runs) right after its k-th checkpoint; its trainer."""
    from boxpush.training.trainer import Trainer

    trainer = Trainer(cfg, run_dir, log=lambda *_: None)
    real_save, saves = trainer.save, []

    def save():
        path = real_save()
        saves.append(trainer.step)
        if len(saves) == k:
            raise Killed()
        return path

    trainer.save = save
    with pytest.raises(Killed):
        trainer.run()
    return trainer


def transfer_protocol(train_sizes, test_sizes, noise, replicas: int, episodes: int, changes=None) -> dict:
    """A transfer.json protocol as ``evaluate.py`` writes it: ``replicas`` kept of twice as many per size, each
    playing ``episodes`` per cell, seed 0, C_r 0.1, the goal-reward score; ``changes`` (a dict) replace or add
    keys."""
    return {
        "train_sizes": train_sizes,
        "test_sizes": test_sizes,
        "noise": noise,
        "episodes": replicas * episodes,
        "seed": 0,
        "rotation_weight": 0.1,
        "score": "goal reward",
        "top_k": {str(i): replicas for i in train_sizes},
        "replicas_available": {str(i): 2 * replicas for i in train_sizes},
        **(changes or {}),
    }
