"""Confirm a study's best design against its base design on fresh replicas with held-out seeds.

A search's best trial is optimistic: it is the maximum of many noisy scores. ``python -m boxpush.design
confirm <storage>`` trains the best trial's design and the base design (the study's ``train_overrides`` alone:
its baseline where it has one, else every searched key at its config default: the paper's weights) as two train.py runs of ``--replicas``
replicas each, from a seed no trial used, and reports best − base with its bootstrap interval and Welch's
test (boxpush.analysis.inference.difference). The runs are ordinary run folders under
``outputs/design/<study>/confirm/``; run the command again to resume them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..errors import ConfigError
from ..training.layout import RESULT_FILE
from .trial import override

ROOT = Path(__file__).resolve().parents[2]  # where train.py is (a clone or an editable install)
HELD_OUT_SEED = 1_000_000  # trials use design.seed + trial number; no search here reaches a million trials


def designs(study, trial_number: int | None = None, log=print) -> dict[str, list[str]]:
    """The overrides of the best (or the given) trial's design and of the base design (where the best trial is
    the baseline, the best other trial: the best design the search found)."""
    from optuna.trial import TrialState

    saved = study.user_attrs.get("design")
    if saved is None:
        raise ConfigError(f"study {study.study_name!r} was not made by design.py (no design recorded)")
    if trial_number is None:
        if len(study.directions) != 1:
            raise ConfigError("a two-objective study has no single best trial: name one with --trial")
        if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
            raise ConfigError(f"study {study.study_name!r} has no complete trial yet")
        trial = study.best_trial
        baseline = study.user_attrs.get("baseline")
        if baseline and trial.params == baseline:  # the base design won: confirm the best new design
            done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            others = [t for t in done if t.params != baseline]
            if not others:
                raise ConfigError(f"study {study.study_name!r} has no complete trial besides its baseline")
            trial = max(others, key=lambda t: t.value)
            log(f"design: the best trial is the baseline itself; confirming the best other trial, {trial.number}")
    else:
        found = [t for t in study.get_trials(deepcopy=False) if t.number == trial_number]
        if not found or found[0].state != TrialState.COMPLETE:
            raise ConfigError(f"study {study.study_name!r} has no complete trial {trial_number}")
        trial = found[0]
    shared = list(saved["train_overrides"])
    best = [*shared, *(override(k, v) for k, v in trial.params.items())]
    # the base design: the study's baseline where it has one (e.g. the ε schedule the search's budget fits),
    # else every searched key at its config default
    base = [*shared, *(override(k, v) for k, v in (study.user_attrs.get("baseline") or {}).items())]
    return {f"best_t{trial.number:04d}": best, "base": base}


def train(overrides: list[str], run_dir: Path, log) -> dict:
    script = ROOT / "train.py"
    if not script.exists():
        raise ConfigError(f"confirm runs train.py, which is not at {script}")
    cmd = [sys.executable, str(script), *overrides, f"hydra.run.dir={run_dir}"]
    log(f"design: confirm: {' '.join(cmd[1:])}")
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir.parent / f"{run_dir.name}.log", "a") as out:
        proc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        raise ConfigError(f"the confirmation run in {run_dir} failed (exit {proc.returncode}); see {run_dir}.log")
    return json.loads((run_dir / RESULT_FILE).read_text())


def confirm(where: str, study_name=None, replicas=10, seed=HELD_OUT_SEED, trial=None, jobs=2, log=print) -> dict:
    from ..analysis.inference import difference
    from .report import load
    from .storage import study_dir

    study = load(where, study_name)
    runs = designs(study, trial, log)
    folder = study_dir(study.study_name) / "confirm"
    common = [f"train.n_seeds={replicas}", f"seed={seed}", "train.progress=false"]
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {
            name: pool.submit(train, [o for o in ov if not o.startswith("train.n_seeds=")] + common, folder / name, log)
            for name, ov in runs.items()
        }
        results = {name: f.result() for name, f in futures.items()}
    best_name = next(n for n in runs if n != "base")
    a, b = results[best_name]["final_scores"], results["base"]["final_scores"]
    d = difference(a, b)
    summary = {
        "study": study.study_name,
        "replicas": replicas,
        "seed": seed,
        "designs": runs,
        "scores": {name: r["final_scores"] for name, r in results.items()},
        "means": {name: r["final_score_mean"] for name, r in results.items()},
        "best_minus_base": d,
    }
    (folder / "confirm.json").write_text(json.dumps(summary, indent=2))
    lo, hi = d["ci95"]
    log(
        f"design: confirm on {replicas} fresh replicas (seed {seed}): {best_name} {summary['means'][best_name]:.1f}, "
        f"base {summary['means']['base']:.1f}; difference {d['difference']:+.1f} [{lo:+.1f}, {hi:+.1f}] "
        f"(95 % bootstrap), Welch p = {d['welch_p']:.3f}; {folder / 'confirm.json'}"
    )
    return summary
