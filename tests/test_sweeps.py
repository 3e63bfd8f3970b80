"""Config groups and sweeps: every preset composes, no dead keys, a joblib multirun and its summary."""

import dataclasses
import inspect
import json
import re
from pathlib import Path

import helpers
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf, open_dict

from boxpush.config import LoggerConfig, TrainConfig, register, to_run_config
from boxpush.env.schema import EnvConfig, RewardConfig, reward_preset
from boxpush.evaluation.schema import TransferConfig
from boxpush.learners.schema import AlgoConfig, IQLConfig, QMIXConfig, VDNConfig

ROOT = helpers.ROOT
CONF = ROOT / "conf"
register()


def names(group):
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.mark.parametrize("experiment", names("experiment"))
@pytest.mark.parametrize("reward", names("reward"))
def test_every_preset_composes_and_validates(experiment, reward):
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=[f"experiment={experiment}", f"reward={reward}"], return_hydra_config=True)
        from hydra.core.hydra_config import HydraConfig

        HydraConfig.instance().set_config(cfg)  # lets ${hydra:...} resolve outside a run
        with open_dict(cfg):
            del cfg["hydra"]
        run = to_run_config(cfg)
    assert run.name == experiment
    assert run.reward == reward_preset(reward)  # Hydra's composition is the Python API's preset
    expected = {"full": 0.1, "no_rotation": 0.0, "rotation_0.05": 0.05, "rotation_0.2": 0.2, "difference": 0.1}
    assert run.reward.rotation == expected.get(reward, 0.0)


def test_paper_experiment_is_table_2():
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=paper", "name=paper"])
    run = to_run_config(cfg)
    a = run.algo
    assert (a.buffer_size, a.batch_size, a.gamma, a.lr, a.eps_init, a.eps_end, a.eps_steps, a.target_update_steps) == (
        1000,
        32,
        0.99,
        0.001,
        1.0,
        0.01,
        250_000,
        200,
    )
    assert run.train.episodes == 16_000 and a.hidden == [64, 128] and not a.double_dqn


def test_transfer_config_composes():
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("transfer", overrides=["sources=[x]"])
    t = OmegaConf.to_object(cfg)
    assert isinstance(t, TransferConfig) and t.test_sizes == list(range(1, 11)) and t.noise == [0.0, 0.1]


def yaml_keys(path: Path) -> set:
    data = OmegaConf.to_container(OmegaConf.load(path))
    data.pop("defaults", None)
    data.pop("hydra", None)
    keys = set()
    for k, v in data.items():
        if isinstance(v, dict):
            keys |= {f"{k}.{kk}" for kk in v}
        else:
            keys.add(k)
    return keys


@pytest.mark.parametrize(
    "schema, files",
    [
        (EnvConfig, ["env/default.yaml"]),
        (RewardConfig, ["reward/full.yaml"]),
        (IQLConfig, ["algo/iql.yaml"]),
        (VDNConfig, ["algo/vdn.yaml"]),
        (QMIXConfig, ["algo/qmix.yaml"]),
        (TrainConfig, ["train/default.yaml"]),
        (LoggerConfig, ["logger/tensorboard.yaml"]),
        (TransferConfig, ["evaluate/default.yaml"]),
    ],
)
def test_every_key_is_documented_and_read_by_the_code(schema, files):
    fields = {f.name for f in dataclasses.fields(schema)}
    lines = "\n".join((CONF / f).read_text() for f in files)
    for name in fields:
        line = next((ln for ln in lines.splitlines() if re.match(rf"\s*{name}\s*:", ln)), None)
        assert line is not None, f"{name} is missing from {files}"
        assert "#" in line, f"{name} has no comment in {files}"
    for name in fields:
        assert reads(schema, name) >= 1, f"{schema.__name__}.{name} is never read outside its schema"


def reads(schema, name: str) -> int:
    """How often the package reads key ``name`` (``.name``, or ``"name"`` as getattr and dicts take it),
    not counting the bodies of ``schema`` and its bases: a ``__post_init__`` that checks a key does not
    make anything use it."""
    sources = "\n".join(p.read_text() for p in (ROOT / "boxpush").rglob("*.py"))
    for cls in schema.__mro__[:-1]:  # the schema, then its bases (object has no source)
        body = inspect.getsource(cls)
        assert body in sources, cls
        sources = sources.replace(body, "")
    return len(re.findall(rf"\.{name}\b", sources)) + len(re.findall(rf"\"{name}\"", sources))


def test_experiment_files_only_set_known_keys():
    # an experiment sets only the algo keys every algorithm has, so it composes with algo=iql, vdn and qmix
    groups = {"env": EnvConfig, "reward": RewardConfig, "algo": AlgoConfig, "train": TrainConfig}
    for path in (CONF / "experiment").glob("*.yaml"):
        for key in yaml_keys(path):
            group, _, name = key.partition(".")
            assert group in groups and name in {f.name for f in dataclasses.fields(groups[group])}, (
                f"{path.name}: {key}"
            )


def run_train(*args, timeout=600):
    return helpers.train(*args, timeout=timeout, check=False)


def test_four_job_multirun_through_joblib_writes_the_summary(tmp_path):
    sweep = tmp_path / "sweep"
    proc = run_train(
        "-m",
        "hydra/launcher=local",
        "env.n_agents=1,2",
        "reward=full,no_rotation",
        *helpers.TINY_SWEEP,
        f"hydra.sweep.dir={sweep}",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = json.loads((sweep / "summary.json").read_text())["jobs"]
    assert len(rows) == 4 and all(r["status"] == "finished" for r in rows)
    assert sorted((r["n_agents"], r["reward"]) for r in rows) == [
        (1, "full"),
        (1, "no_rotation"),
        (2, "full"),
        (2, "no_rotation"),
    ]
    assert {r["job"] for r in rows} == {
        "n1_s0_full_j0",
        "n1_s0_no_rotation_j1",
        "n2_s0_full_j2",
        "n2_s0_no_rotation_j3",
    }
    assert all(len(r["final_scores"]) == 2 and Path(r["networks"]).exists() for r in rows)
    csv_lines = (sweep / "summary.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 5 and csv_lines[0].startswith("job,status,reason,n_agents")

    # the standalone command rebuilds it, and names jobs that did not finish
    (sweep / "n2_s0_full_j2" / "result.json").unlink()
    out = helpers.run_script("-m", "boxpush.training.sweep", sweep)
    assert out.returncode == 0 and "3 of 4 jobs finished" in out.stdout and "unfinished: n2_s0_full_j2" in out.stdout
    rows = json.loads((sweep / "summary.json").read_text())["jobs"]
    assert [r["status"] for r in rows].count("unfinished") == 1


def test_a_bad_job_fails_alone_and_the_summary_names_its_reason(tmp_path):
    """A job of a multirun that stops on bad input does not abort the sweep: the other jobs run, the summary
    is written with the job as failed and its one-line reason, and the multirun exits 1."""
    sweep = tmp_path / "sweep"
    proc = run_train(
        "-m",
        "algo.batch_size=16,5000",
        "env.n_agents=1",
        "train.episodes=3",
        "algo.eps_steps=100",
        "train.eval_every_steps=0",
        "train.final_eval_episodes=1",
        "train.progress=false",
        f"hydra.sweep.dir={sweep}",
    )
    assert proc.returncode == 1, proc.stderr[-3000:]
    rows = {r["job"]: r for r in json.loads((sweep / "summary.json").read_text())["jobs"]}
    assert {j: r["status"] for j, r in rows.items()} == {"n1_s0_full_j0": "finished", "n1_s0_full_j1": "failed"}
    reason = rows["n1_s0_full_j1"]["reason"]
    assert "algo.batch_size (5000) must not exceed algo.buffer_size (1000)" in reason and "\n" not in reason
    assert f"failed: n1_s0_full_j1: {reason}" in proc.stdout


def test_two_sweeps_in_the_same_second_do_not_collide():
    register()
    from omegaconf import OmegaConf as OC

    a = OC.create({"d": "${boxpush_token:}"})
    b = OC.create({"d": "${boxpush_token:}"})
    assert a.d == a.d and a.d != b.d  # cached within one launch, drawn anew for the next


@pytest.mark.parametrize(
    "args, message",
    [
        (["env.n_agnts=3"], "n_agnts"),
        (["train.episodes=-1"], "train.episodes must be >= 1"),
    ],
)
def test_bad_multirun_overrides_fail_with_a_clear_message(args, message, tmp_path):
    proc = run_train("-m", "seed=0,1", *args, f"hydra.sweep.dir={tmp_path / 's'}", timeout=120)
    assert proc.returncode != 0
    assert message in proc.stderr, proc.stderr[-2000:]


def test_slurm_preset_composes_with_its_documented_keys():
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    proc = run_train("hydra/launcher=slurm", "hydra.launcher.partition=debug", "--cfg", "hydra", timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    launcher = OmegaConf.create(proc.stdout)["hydra"]["launcher"]
    assert launcher["_target_"].endswith("SlurmLauncher") and launcher["partition"] == "debug"
    for key in ("timeout_min", "cpus_per_task", "mem_gb", "array_parallelism", "max_num_timeout", "account", "qos"):
        assert key in launcher, key


def test_rerunning_an_interrupted_multirun_only_finishes_what_is_unfinished(tmp_path):
    sweep = tmp_path / "sweep"
    args = [
        "-m",
        "hydra/launcher=local",
        "env.n_agents=1,2",
        "train.n_seeds=2",
        "train.episodes=4",
        "algo.eps_steps=100",
        "train.eval_every_steps=0",
        "train.final_eval_episodes=2",
        "train.checkpoint_every_steps=20",
        "train.progress=false",
        f"hydra.sweep.dir={sweep}",
    ]
    assert run_train(*args).returncode == 0
    done, cut = sweep / "n1_s0_full_j0", sweep / "n2_s0_full_j1"
    # job 1 "was killed" after its last checkpoint: no result, no final networks
    (cut / "result.json").unlink()
    (cut / "final_networks.pt").unlink()
    stamp = (done / "final_networks.pt").stat().st_mtime_ns
    proc = run_train(*args)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (done / "final_networks.pt").stat().st_mtime_ns == stamp  # finished job skipped
    assert (cut / "result.json").exists() and (cut / "final_networks.pt").exists()  # unfinished job completed
    rows = json.loads((sweep / "summary.json").read_text())["jobs"]
    assert [r["status"] for r in rows] == ["finished", "finished"]
