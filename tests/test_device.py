"""``train.device``: the learners on a GPU, the worlds on the CPU.

What a CPU-only machine can check runs everywhere: the setting's validation, ``auto`` on a GPU, a CPU run
resumed on a GPU, the refusal of a device the machine lacks. The tests marked ``cuda`` need a CUDA device
and are skipped without one: the update on the GPU against the CPU's, and a run trained on the GPU that
resumes on the CPU.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace

import helpers
import pytest
import torch
from hydra import compose, initialize_config_dir

from boxpush.config import ConfigError, register, to_run_config
from boxpush.learners import auto_update, native
from boxpush.learners.registry import DeviceError, learner_device, make_learners
from boxpush.learners.schema import IQLConfig, QMIXConfig
from boxpush.training.run_folder import concrete_update, config_diffs, write_run_file

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def run_config(*overrides: str):
    register()
    with initialize_config_dir(str(helpers.ROOT / "conf"), version_base="1.3"):
        return to_run_config(compose("config", overrides=[*overrides, "name=x"]))


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["train.device=gpu"], "train.device must be cpu, cuda or cuda:<index>, got 'gpu'"),
        (["train.device=cuda:x"], "train.device must be cpu, cuda or cuda:<index>"),
        (["train.device=cuda", "algo.update=native"], "algo.update=native is compiled CPU code"),
    ],
)
def test_a_bad_device_setting_is_refused_when_the_config_is_built(overrides, message):
    with pytest.raises(ConfigError, match=message):
        run_config(*overrides)


def test_a_device_is_accepted_by_the_config_and_may_change_on_resume():
    from boxpush.training.run_folder import MAY_CHANGE

    assert run_config("train.device=cuda:1").train.device == "cuda:1"  # (checked against the machine later)
    assert ("train", "device") in MAY_CHANGE


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA device")
def test_a_device_this_machine_lacks_is_refused_in_one_line_and_nothing_is_written(tmp_path):
    with pytest.raises(DeviceError, match="sees no CUDA device here; use train.device=cpu"):
        learner_device("cuda")
    proc = helpers.train("train.device=cuda", f"hydra.run.dir={tmp_path / 'run'}", check=False, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "boxpush: error: train.device=cuda: this torch" in proc.stderr and "Traceback" not in proc.stderr
    assert "to resume this run" not in proc.stdout  # (refused before the resume hint)
    assert not (tmp_path / "run").exists()


def test_auto_is_fused_on_a_gpu_and_says_why():
    update, why = auto_update.resolve(IQLConfig(), 16, 76, "cuda:0")
    assert update == "fused" and "cuda:0" in why and "CPU only" in why
    assert auto_update.resolve(IQLConfig(update="autograd"), 16, 76, "cuda") == ("autograd", "set by algo.update")


def test_a_native_run_resumed_on_a_gpu_goes_on_fused_and_records_why(tmp_path):
    write_run_file(tmp_path, run_config(), {}, {"auto": "native", "why": "timed now"})
    saved = json.loads((tmp_path / "run.json").read_text())
    saved["config"]["algo"]["update"] = "native"  # what a run started with auto records once auto chose native
    (tmp_path / "run.json").write_text(json.dumps(saved))
    cfg, choice = concrete_update(run_config("train.device=cuda"), tmp_path)  # algo.update=auto, as it began
    assert cfg.algo.update == "fused" and cfg.train.device == "cuda"
    assert choice == {"auto": "fused", "why": "this run began with native on the CPU; on cuda it goes on fused"}
    assert config_diffs(saved["config"], asdict(cfg)) == []  # its checkpoint's settings do not refuse the resume
    assert config_diffs(saved["config"], asdict(replace(cfg, train=replace(cfg.train, device="cpu")))) == [
        "algo.update: 'native' -> 'fused'"  # (on the CPU a native run goes on native: concrete_update)
    ]
    if not native.unavailable_reason():  # the same folder on the CPU goes on as it began
        assert concrete_update(run_config(), tmp_path)[0].algo.update == "native"


@cuda
@pytest.mark.parametrize(
    "cfg",
    [IQLConfig(update="fused", learning_starts=32), IQLConfig(update="autograd"), QMIXConfig()],
    ids=["iql-fused", "iql-autograd", "qmix"],
)
def test_learners_on_a_gpu_update_as_on_the_cpu(cfg):
    """The same seed on both devices: the same initial weights and memory, the same replay draws (made on
    the CPU), so the first update's gradients and the losses of five updates differ only by float rounding.
    The weights after five Adam steps are compared more loosely: Adam's m / sqrt(v) turns a rounding-sized
    difference in a near-zero gradient into one of up to about lr / 10 (a real error moves them by ~lr)."""
    on = {}
    for device in ("cpu", "cuda"):
        torch.manual_seed(0)
        learners = helpers.filled_learners(cfg, (2, 3), 76, steps=60, seed=0)
        if device == "cuda":  # the same learners, moved: rebuild on the device and load the CPU state
            moved = make_learners(cfg, (2, 3), 76, generator=torch.Generator(), device="cuda")
            moved.load_state_dict(learners.state_dict())
            learners = moved
        torch.manual_seed(1)
        losses = [learners.update()]
        grads = {k: v.grad.detach().cpu() for k, v in learners.qnet.params().items()}
        losses += [learners.update() for _ in range(4)]
        assert all(x.device.type == "cpu" for x in losses)
        on[device] = torch.stack(losses), grads, {k: v.detach().cpu() for k, v in learners.qnet.params().items()}
    torch.testing.assert_close(on["cuda"][0], on["cpu"][0], rtol=1e-4, atol=1e-5)
    for k, v in on["cpu"][1].items():
        torch.testing.assert_close(on["cuda"][1][k], v, rtol=1e-4, atol=1e-6)
    for k, v in on["cpu"][2].items():
        torch.testing.assert_close(on["cuda"][2][k], v, rtol=1e-4, atol=2e-4)


@cuda
def test_a_run_trained_on_a_gpu_resumes_on_the_cpu_and_its_files_load_anywhere(tmp_path):
    from boxpush.training.trainer import Trainer

    cfg = helpers.short_run_config(n_agents=2, seeds=2, episodes=12)
    gpu = replace(cfg, train=replace(cfg.train, device="cuda"))
    helpers.run_until_checkpoints(tmp_path / "run", 2, gpu)
    result = Trainer(cfg, tmp_path / "run", log=lambda *_: None).run()  # the same folder, on the CPU
    assert len(result["final_scores"]) == 2
    Trainer(gpu, tmp_path / "on_gpu", log=lambda *_: None).run()  # a whole run on the GPU
    for run in ("run", "on_gpu"):  # (loaded where they were saved: the files hold CPU tensors)
        final = torch.load(tmp_path / run / "final_networks.pt", weights_only=True)
        assert all(v.device.type == "cpu" for v in final["params"].values()), run
