"""Whose run a run folder holds: run.json, and the policy for starting, resuming or refusing a folder.

A run folder belongs to one run: its ``run.json`` records the whole configuration, and a later start in the
same folder resumes only with the same settings (``config_diffs``; the keys in ``MAY_CHANGE`` excepted). A
folder without a checkpoint is new, this run's own before its first checkpoint, finished (result and
networks kept, checkpoints deleted), or refused (``check_folder_without_checkpoint``).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, replace
from pathlib import Path

from ..config import RunConfig
from ..env.schema import recorded_env
from ..learners import auto_update
from . import checkpoint as ckpt
from .layout import RESULT_FILE, RUN_FILE

# Keys that may change between a run's sessions: they change neither its numbers nor its records.
MAY_CHANGE = {
    ("train", "threads"),
    ("train", "progress"),
    ("train", "checkpoint_every_steps"),
    ("train", "log_every_steps"),
    ("logger", "offline"),  # a W&B run written offline may go on online, or the reverse
    # a run may move between a GPU and the CPU (its numbers then go on up to float rounding, not bit for bit)
    ("train", "device"),
}
RUN_FORMAT = "boxpush.run/1"


class _Absent:
    def __repr__(self) -> str:
        return "absent"


ABSENT = _Absent()  # a key the saved configuration lacks
HYDRA_OWN = {".hydra", ".lock", ".boxpush-hydra"}  # what Hydra, the lock and the entry put into a run folder, not a run


def config_diffs(saved: dict, current: dict) -> list[str]:
    """``key: saved -> current`` for every setting that differs, except those that may change (a key the
    saved run did not have, from another release, differs from every value; ``include_beta`` reads as the
    ``obs_scalars`` it meant: ``env.recorded_env``; a native run's update as fused where it goes on on a
    GPU)."""
    saved = {**saved, "env": recorded_env(saved.get("env", {}))}
    algo, device = saved.get("algo", {}), current.get("train", {}).get("device", "cpu")
    if algo.get("update") == "native" and current.get("algo", {}).get("update") == "fused" and device != "cpu":
        saved["algo"] = {**algo, "update": "fused"}  # a native run goes on fused on a GPU (concrete_update)
    was = lambda g, k: saved.get(g, {}).get(k, ABSENT)
    diffs = [
        f"{g}.{k}: {was(g, k)!r} -> {current[g][k]!r}"
        for g in current
        if isinstance(current[g], dict)
        for k in current[g]
        if (g, k) not in MAY_CHANGE and was(g, k) != current[g][k]
    ]
    diffs += [f"{k}: {saved.get(k)!r} -> {current[k]!r}" for k in ("seed",) if saved.get(k) != current[k]]
    return diffs


def refuse_other_configuration(run_dir: Path, diffs: list[str]) -> None:
    """The one-line refusal of a folder whose run has another configuration (``config_diffs``); a run whose
    configuration lacks keys of this release was written by another release, which no setting matches."""
    if not diffs:
        return
    absent = [d.split(":")[0] for d in diffs if ": absent ->" in d]
    if absent:
        raise ckpt.CheckpointError(
            f"{run_dir} holds a run of another boxpush release (its configuration has no "
            f"{', '.join(absent[:4])}{' …' if len(absent) > 4 else ''}); its files stay as they are; "
            "choose a new run folder, or resume it with that release"
        )
    raise ckpt.CheckpointError(
        f"{run_dir} holds a run with another configuration ({'; '.join(diffs)}); "
        "resume with the original settings or choose a new run folder"
    )


def read_run_file(run_dir: Path) -> dict | None:
    """A run folder's ``run.json`` (None if absent or unreadable)."""
    try:
        data = json.loads((Path(run_dir) / RUN_FILE).read_text())
    except (OSError, ValueError):
        return None
    return (
        data
        if isinstance(data, dict) and data.get("format") == RUN_FORMAT and isinstance(data.get("config"), dict)
        else None
    )


def readable_json(path: Path) -> bool:
    try:
        json.loads(path.read_text())
        return True
    except (OSError, ValueError):
        return False


def concrete_update(cfg: RunConfig, run_dir: Path) -> tuple[RunConfig, dict | None]:
    """``algo.update=auto`` made concrete: the update this run folder's run already used (a resume goes
    on as it began, bit for bit; a native run resumed on a GPU goes on fused), else the one ``auto`` picks
    for this machine and ``train.device``. Returns the config and the choice with its reason (None where
    ``algo.update`` was not ``auto``), which run.json records (``update_choice``)."""
    if getattr(cfg.algo, "update", None) != "auto":
        return cfg, None
    run = read_run_file(run_dir)
    saved = None if run is None else run["config"].get("algo", {}).get("update")
    if saved == "native" and cfg.train.device != "cpu":  # a CPU run resumed on a GPU: the kernel cannot go along
        update = "fused"
        choice = {
            "auto": update,
            "why": f"this run began with native on the CPU; on {cfg.train.device} it goes on fused",
        }
    elif saved not in (None, "auto"):  # a resume goes on with it, and keeps the reason it was chosen for
        update, previous = saved, run.get("update_choice") or {}
        why = previous.get("why") if previous.get("auto") == saved else None
        began_on = run["config"].get("train", {}).get("device", "cpu")
        if began_on != cfg.train.device:  # (the reason it was chosen there does not hold here)
            why = f"this run began with {saved} on {began_on}"
        choice = {"auto": update, "why": why or f"this run folder's run began with {saved}"}
    else:
        group_size = cfg.train.n_seeds * cfg.env.n_agents
        update, why = auto_update.resolve(cfg.algo, group_size, cfg.env.obs_size, cfg.train.device)
        choice = {"auto": update, "why": why}
    return replace(cfg, algo=replace(cfg.algo, update=update)), choice  # (re-validated: native must build here)


def check_folder_without_checkpoint(run_dir: Path, cfg: RunConfig) -> dict | None:
    """A folder with no checkpoint: new (only what Hydra put there), this run's own (its run.json),
    finished (result and networks kept, checkpoints deleted: returns its result), or refused."""
    run = read_run_file(run_dir)
    if run is None and readable_json(run_dir / RESULT_FILE) and (run_dir / ckpt.FINAL).exists():
        raise ckpt.CheckpointError(
            f"{run_dir} holds a finished run from before run.json existed, and no "
            "checkpoint to check its settings against; its results stay as they are; "
            "choose a new run folder"
        )
    if run is None:
        foreign = sorted(
            p.name + ("/" if p.is_dir() else "")
            for p in run_dir.iterdir()
            if p.name not in HYDRA_OWN and not (p.is_file() and p.suffix == ".log")
        )
        if foreign:
            shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
            raise ckpt.CheckpointError(
                f"{run_dir} holds files but no boxpush run of its own ({shown}); choose an empty or new run folder"
            )
        return None
    refuse_other_configuration(run_dir, config_diffs(run["config"], asdict(cfg)))
    result_file = run_dir / RESULT_FILE
    if result_file.exists() or (run_dir / ckpt.FINAL).exists():
        if readable_json(result_file) and (run_dir / ckpt.FINAL).exists():
            return json.loads(result_file.read_text())
        raise ckpt.CheckpointError(
            f"{run_dir} holds a finished run whose result.json or {ckpt.FINAL} is "
            "missing or damaged, and no checkpoint to redo its end from; choose a new run folder"
        )
    return None


def write_run_file(run_dir: Path, cfg: RunConfig, meta: dict, update_choice: dict | None) -> None:
    """run.json: the run's whole configuration (what a resume is checked against), the entry's metadata and
    how ``auto`` chose the update; written atomically."""
    data = {"format": RUN_FORMAT, "config": asdict(cfg), **meta}
    if update_choice is not None:
        data["update_choice"] = update_choice
    tmp = run_dir / f".{RUN_FILE}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(run_dir / RUN_FILE)
