"""What ``train.py`` does once Hydra has composed the config: validate, announce, train, report."""

from __future__ import annotations

import logging
import platform
import shlex
import shutil
import sys
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ..errors import BoxpushError, ConfigError
from .layout import FAILED_FILE

HYDRA_COPY = ".boxpush-hydra"  # the .hydra/ files of the start that the run's own files belong to


def versions() -> str:
    import pymunk
    import tensordict
    import torch
    import torchrl

    return (
        f"python {platform.python_version()}, torch {torch.__version__}, torchrl {torchrl.__version__}, "
        f"tensordict {tensordict.__version__}, pymunk {pymunk.version}"
    )


class JobFailed(Exception):
    """A multirun job stopped with a one-line reason (already printed and written to its folder)."""


_job_dir: Path | None = None  # set while a multirun job runs: fail() with code 2 then records and returns


def fail(message: str, code: int = 2):
    print(f"boxpush: error: {message}", file=sys.stderr)
    if _job_dir is not None and code == 2:
        # In a multirun, exiting would abort the whole sweep (joblib, submitit and Hydra's own launcher all
        # raise for a job that exits), and no summary would be written: the job records why it failed in its
        # folder and returns; the sweep summary lists it with that reason and the multirun exits 1.
        try:
            (_job_dir / FAILED_FILE).write_text(message + "\n")
        except OSError:
            pass
        raise JobFailed(message)
    sys.exit(code)


def remove_unused_run_folder(run_dir: Path) -> None:
    """Remove a run folder that holds only what Hydra wrote on its way to a refused start (``.hydra/`` and
    the job log), so that a configuration error leaves no folder named like a real run; then the folders
    above it that are left empty, up to the working directory (``outputs/<kind>/<date>/``)."""
    try:
        entries = list(run_dir.iterdir())
    except OSError:
        return
    if all(p.name == ".hydra" or (p.is_file() and p.suffix == ".log") for p in entries):
        shutil.rmtree(run_dir, ignore_errors=True)
        remove_empty_parents(run_dir)


def remove_empty_parents(path: Path) -> None:
    """rmdir each folder above ``path`` while it is empty and below the working directory."""
    here = Path.cwd().resolve()
    for parent in Path(path).resolve().parents:
        if parent == here or here not in parent.parents:
            return
        try:
            parent.rmdir()
        except OSError:  # not empty (or not ours to remove): the folders above it are not empty either
            return


def keep_hydra_files(run_dir: Path) -> None:
    """Copy the accepted start's .hydra/ files aside, to put back when a later start is refused."""
    src = run_dir / ".hydra"
    if src.is_dir():
        dst = run_dir / HYDRA_COPY
        dst.mkdir(exist_ok=True)
        for f in src.glob("*.yaml"):
            shutil.copy2(f, dst / f.name)


def restore_hydra_files(run_dir: Path) -> None:
    """Undo what Hydra wrote for a refused start: its .hydra/ describes the refused settings, not the run."""
    src = run_dir / HYDRA_COPY
    if src.is_dir():
        for f in src.glob("*.yaml"):
            shutil.copy2(f, run_dir / ".hydra" / f.name)


def train_from_hydra(cfg: DictConfig) -> dict:
    """Train the composed run; in a multirun, a job that fails with a one-line reason returns
    ``{"failed": reason}`` (see :func:`fail`)."""
    global _job_dir
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    # torchrl logs each replay storage's shape at INFO, with raw colour codes that land in log files
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    hc = HydraConfig.get()
    if hc.mode == RunMode.MULTIRUN:
        _job_dir = Path(hc.runtime.output_dir)
        (_job_dir / FAILED_FILE).unlink(missing_ok=True)  # a job run again drops the reason of an earlier failure
    try:
        return _train_from_hydra(cfg)
    except JobFailed as exc:
        return {"failed": str(exc)}
    finally:
        _job_dir = None


def _train_from_hydra(cfg: DictConfig) -> dict:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from ..config import to_run_config

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    single = hc.mode == RunMode.RUN  # in a multirun, a failed job keeps its folder: the summary lists it as failed
    try:
        run_cfg = to_run_config(cfg)
    except ConfigError as exc:
        if single:
            remove_unused_run_folder(run_dir)
        fail(f"bad configuration: {exc}")
    # torch, torchrl and pymunk only once the configuration is accepted: a typo is refused without their
    # imports (docs/benchmarks.md, "The test suite")
    from ..learners.registry import DeviceError, learner_device
    from .checkpoint import RunLocked, no_space
    from .logging import command
    from .resources import ResourceError
    from .trainer import Trainer

    try:  # (before the resume hint: a run on a device this machine lacks is not one to resume here)
        learner_device(run_cfg.train.device)
    except DeviceError as exc:
        if single:
            remove_unused_run_folder(run_dir)
        fail(str(exc))

    overrides = [o for o in hc.overrides.task if not o.startswith("hydra.run.dir=")]
    print(f"boxpush: {versions()}")
    resume = " ".join(
        [command("python"), "train.py", *map(shlex.quote, overrides), shlex.quote(f"hydra.run.dir={run_dir}")]
    )
    print(f"boxpush: experiment {run_cfg.name!r}; to resume this run if interrupted:\n  {resume}")
    meta = {
        "choices": {k: v for k, v in OmegaConf.to_container(hc.runtime.choices).items() if not k.startswith("hydra")},
        "overrides": list(hc.overrides.task),
    }
    try:
        trainer = Trainer(run_cfg, run_dir, meta=meta)
    except ResourceError as exc:
        if single:
            remove_unused_run_folder(run_dir)
        fail(str(exc))
    except BoxpushError as exc:  # refused: this folder belongs to another start, or its files are damaged
        restore_hydra_files(run_dir)
        if single and not isinstance(exc, RunLocked):
            remove_unused_run_folder(run_dir)
        fail(str(exc))
    except KeyboardInterrupt:
        fail("interrupted (SIGINT) before training started; nothing was changed", 130)
    except OSError as exc:
        if no_space(exc):
            fail(f"no space left on device in {run_dir}; the files already there are kept")
        raise
    # Hydra saves the job's config with its interpolations (``name: ${hydra:runtime.choices.experiment}``),
    # which resolve only inside Hydra; the copy a reader opens shows the values this run uses.
    saved = run_dir / ".hydra" / "config.yaml"
    try:
        OmegaConf.save(cfg, saved.with_name("config.yaml.tmp"), resolve=True)
        saved.with_name("config.yaml.tmp").replace(saved)  # atomic: Hydra's file stays whole if this fails
    except OSError as exc:
        if no_space(exc):
            fail(f"no space left on device in {run_dir}; the files already there are kept")
        raise
    keep_hydra_files(run_dir)
    try:
        return trainer.run()
    except BoxpushError as exc:  # a diverged loss, a damaged record, a full machine: one line, exit 1
        fail(str(exc))
    except KeyboardInterrupt:  # outside the loop (start-up, final evaluation): the last checkpoint stays
        fail(f"interrupted (SIGINT) outside the training loop; the last checkpoint in {run_dir} is kept", 130)
    except OSError as exc:
        if no_space(exc):
            fail(
                f"no space left on device while writing into {run_dir}; the last checkpoint is kept; free some "
                "space and run the same command again to resume"
            )
        raise
