"""Tables and figures of a design study, for docs/ and for readers without a browser
(``python -m boxpush.design report <storage>``; optuna-dashboard is the interactive view).

Writes into ``--out`` (default ``outputs/design/<study>/report/``): ``trials.csv`` (every trial: state,
score, parameters, seed, budget, run folder, per-replica scores, where it was pruned, why it failed),
``history.png`` (optimisation history), ``importances.png`` (parameter importances by PED-ANOVA, Optuna's
default evaluator), ``slice.png`` (score against each parameter), ``contour.png`` (the two most important
parameters) and, for two objectives, ``pareto.png``. The figures are Optuna's own (``optuna.visualization.matplotlib``).
"""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

from optuna.exceptions import ExperimentalWarning

from ..errors import ConfigError

warnings.filterwarnings("ignore", category=ExperimentalWarning)  # retry_history and the matplotlib figures

TRIAL_FIELDS = (
    "number",
    "state",
    "score",
    "steps_to_target",
    "seed",
    "budget",
    "env_steps",
    "final_scores",
    "pruned_at_step",
    "retry_of",
    "duration_s",
    "reason",
    "note",
    "run_dir",
)


def storage_spec(where: str) -> str:
    """A study file or URL as a ``design.storage`` value: ``x.db`` is SQLite, ``x.journal`` a journal file."""
    if "://" in where or where.startswith("journal:"):
        return where
    path = Path(where)
    if not path.exists():
        raise ConfigError(f"no study storage at {where}")
    return f"journal:{path}" if path.suffix in (".journal", ".log") else f"sqlite:///{path}"


def load(where: str, study: str | None = None):
    """The study kept at ``where`` (its only study, or the one named ``study``)."""
    import optuna

    from .storage import open_storage

    storage = open_storage(storage_spec(where), study or "", create=False)
    names = [s.study_name for s in optuna.get_all_study_summaries(storage)]
    if study is None:
        if len(names) != 1:
            raise ConfigError(f"{where} holds {len(names)} studies ({', '.join(names)}): name one with --study")
        study = names[0]
    if study not in names:
        raise ConfigError(f"{where} holds no study named {study!r} (it holds: {', '.join(names) or 'none'})")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna.load_study(study_name=study, storage=storage)


def trial_rows(study) -> list[dict]:
    from optuna.storages import RetryHeartbeatStaleTrialCallback

    rows = []
    for t in study.get_trials(deepcopy=False):
        values = t.values or []
        history = RetryHeartbeatStaleTrialCallback.retry_history(t)
        row = {
            "number": t.number,
            "state": t.state.name.lower(),
            "score": values[0] if values else "",
            "steps_to_target": values[1] if len(values) > 1 else "",
            "retry_of": history[0] if history else "",
            "duration_s": round(t.duration.total_seconds(), 1) if t.duration is not None else "",
            **{k: t.user_attrs.get(k, "") for k in ("seed", "budget", "env_steps", "pruned_at_step", "reason")},
            "note": t.user_attrs.get("note", ""),  # the baseline's "baseline"
            "final_scores": json.dumps(t.user_attrs["final_scores"]) if "final_scores" in t.user_attrs else "",
            "run_dir": t.user_attrs.get("run_dir", ""),
        }
        row.update({f"param:{k}": v for k, v in t.params.items()})
        rows.append(row)
    return rows


def write_trials(study, path: Path) -> list[dict]:
    rows = trial_rows(study)
    params = sorted({k for r in rows for k in r if k.startswith("param:")})
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[*TRIAL_FIELDS, *params])
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in w.fieldnames})
    return rows


def write_figures(study, out: Path) -> list[Path]:
    """Optuna's matplotlib figures of the study's complete trials; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna.visualization.matplotlib as vis
    from optuna.trial import TrialState

    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    written = []
    single = len(study.directions) == 1
    score = None if single else (lambda t: t.values[0])
    name = "final greedy score"

    def save(fig_name: str, draw) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Optuna marks its matplotlib backend experimental
            ax = draw()
        fig = (ax.flat[0] if hasattr(ax, "flat") else ax).figure
        fig.set_size_inches(max(fig.get_size_inches()[0], 8), max(fig.get_size_inches()[1], 5))
        fig.savefig(out / fig_name, dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(out / fig_name)

    if not done:
        return written
    save("history.png", lambda: vis.plot_optimization_history(study, target=score, target_name=name))
    save("slice.png", lambda: vis.plot_slice(study, target=score, target_name=name))
    params = list(done[0].params)
    if len(done) >= 2 and len(params) >= 2:
        from optuna.importance import get_param_importances

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ranked = list(get_param_importances(study, target=score))
        save("importances.png", lambda: vis.plot_param_importances(study, target=score, target_name=name))
        save("contour.png", lambda: vis.plot_contour(study, params=ranked[:2], target=score, target_name=name))
    if not single:
        save("pareto.png", lambda: vis.plot_pareto_front(study, target_names=[name, "env steps to the target"]))
    return written


def report(where: str, study_name: str | None = None, out: Path | None = None, log=print) -> dict:
    from .storage import study_dir

    study = load(where, study_name)
    out = Path(out) if out is not None else study_dir(study.study_name) / "report"
    out.mkdir(parents=True, exist_ok=True)
    rows = write_trials(study, out / "trials.csv")
    figures = write_figures(study, out)
    states = {}
    for r in rows:
        states[r["state"]] = states.get(r["state"], 0) + 1
    log(f"design: study {study.study_name!r}: {len(rows)} trials ({', '.join(f'{v} {k}' for k, v in states.items())})")
    summary = {"study": study.study_name, "trials": len(rows), "states": states}
    if len(study.directions) == 1 and states.get("complete"):
        best = study.best_trial
        summary["best"] = {"number": best.number, "score": best.value, "params": best.params}
        log(f"design: best: trial {best.number}, score {best.value:.1f}, {best.params}")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    log(f"design: wrote {out / 'trials.csv'}" + "".join(f", {p.name}" for p in figures) + f" and summary.json in {out}")
    return summary
