"""One trial of a design search: compose its train.py config, train it in this process, score it.

Every trial is a normal run folder (``outputs/design/<study>/trials/<number>/``): run.json, episodes.csv,
TensorBoard, result.json and final_networks.pt, plus Hydra's ``.hydra/`` files, so that ``train.py
<overrides> hydra.run.dir=<folder>`` resumes it and every analysis command reads it. Trials run in the
worker's own process (not a ``train.py`` subprocess) so that the trainer's signal handling is the worker's:
on Slurm a time limit or a pre-emption checkpoints the trial and requeues the worker, as for a train.py job.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from omegaconf import OmegaConf, open_dict

from ..config import RunConfig, to_run_config
from ..errors import ConfigError
from .schema import DesignConfig, ParamSpec

TRIALS = "trials"
EVALUATIONS = "design_evaluations.csv"  # (step, score) of every periodic greedy evaluation of the trial
TRIAL_LOG = "train.log"  # what the trainer prints, one trial's lines


def trial_name(study: str, number: int) -> str:
    return f"{study}-t{number:04d}"


def compose(overrides: list[str]):
    """The composed train.py config (``conf/config.yaml``) of ``overrides`` and its group choices; raises
    ConfigError with Hydra's one-line message. Needs Hydra's global state (inside design.py, or
    ``hydra.initialize_config_dir`` in a test)."""
    from hydra import compose as hydra_compose
    from hydra.errors import HydraException

    from ..cli import hydra_message

    try:
        cfg = hydra_compose(config_name="config", overrides=overrides, return_hydra_config=True)
    except HydraException as exc:
        raise ConfigError(hydra_message(exc)) from None
    choices = {k: v for k, v in OmegaConf.to_container(cfg.hydra.runtime.choices).items() if not k.startswith("hydra")}
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg, choices


def override(key: str, value) -> str:
    """A Hydra override that sets ``key`` to ``value`` (a string is quoted; a float keeps its repr)."""
    return f"{key}={value!r}" if isinstance(value, (str, float)) else f"{key}={value}"


def run_config(design: DesignConfig, values: dict, seed: int, name: str, explain: bool = True):
    """(validated RunConfig, composed DictConfig, overrides, choices) of one trial; a refused config's message
    ends with the trial's overrides where ``explain``."""
    overrides = [
        *design.train_overrides,
        *(override(k, v) for k, v in values.items()),
        f"seed={seed}",
        f"name={name}",
        "train.progress=false",  # the worker prints one line per trial; the trial's own lines go to its log
    ]
    cfg, choices = compose(overrides)
    try:
        return to_run_config(cfg), cfg, overrides, choices
    except ConfigError as exc:
        if not explain:
            raise
        raise ConfigError(f"{exc} (with {' '.join(overrides)})") from None


def check_space(design: DesignConfig) -> RunConfig:
    """Compose and validate the trial config at every end of every axis (one axis at a time, the others at
    their low end), so that an unknown key or a value outside a key's range fails before the first trial;
    returns the config at all low ends."""
    low = {k: spec.ends()[0] for k, spec in design.params.items()}
    base = run_config(design, low, 0, "check", explain=False)[0]
    check_budget(design, base)
    for key, spec in design.params.items():
        for value in spec.ends()[1:]:
            try:
                run_config(design, {**low, key: value}, 0, "check", explain=False)
            except ConfigError as exc:
                raise ConfigError(f"design.params.{key} reaches a value no run accepts: {exc}") from None
    return base


def check_budget(design: DesignConfig, base: RunConfig) -> None:
    """A trial budget that ends before ε is annealed, at any ε schedule the space allows, is refused."""
    spec = design.params.get("algo.eps_steps")
    eps_steps = max(spec.ends()) if spec is not None else getattr(base.algo, "eps_steps", 0)
    tc = base.train
    budget = tc.env_steps or tc.episodes * base.env.max_steps  # episodes: at most max_steps steps each
    if design.objective == "score_and_steps" or design.pruner != "none":
        every = tc.eval_every_steps
        use = "the steps-to-target objective" if design.objective == "score_and_steps" else "the pruner"
        if not every or (tc.env_steps and every > tc.env_steps):
            raise ConfigError(
                f"{use} reads the periodic greedy evaluations, but train.eval_every_steps={every} makes none "
                "within the budget; set it (e.g. a fifth of the budget) or design.pruner=none"
            )
        if design.pruner != "none" and tc.env_steps and design.pruner_warmup_steps >= tc.env_steps:
            raise ConfigError(
                f"design.pruner_warmup_steps ({design.pruner_warmup_steps:,}) is not below the budget "
                f"(train.env_steps={tc.env_steps:,}): nothing would be pruned; lower it or set design.pruner=none"
            )
    if budget < eps_steps:
        what = (
            f"train.env_steps={tc.env_steps:,}"
            if tc.env_steps
            else (f"train.episodes={tc.episodes:,} x env.max_steps={base.env.max_steps} = {budget:,} env steps at most")
        )
        raise ConfigError(
            f"the trial budget ({what}) ends before ε is annealed (algo.eps_steps up to {eps_steps:,}): every "
            "trial would stop while still exploring"
        )


def suggest(trial, key: str, spec: ParamSpec):
    """The trial's value of one axis (a re-queued trial gets its fixed value back)."""
    if spec.type == "categorical":
        return trial.suggest_categorical(key, list(spec.choices))
    if spec.type == "int":
        return trial.suggest_int(key, int(spec.low), int(spec.high), step=int(spec.step or 1), log=spec.log)
    return trial.suggest_float(key, float(spec.low), float(spec.high), step=spec.step, log=spec.log)


class EvaluationLog:
    """The periodic greedy evaluations of one trial, kept in its folder so that a retry that resumes the run
    knows the evaluations made before the checkpoint (for the steps-to-target objective)."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / EVALUATIONS
        self.rows: list[tuple[int, float]] = []
        if self.path.exists():
            with open(self.path) as f:
                self.rows = [(int(r["step"]), float(r["score"])) for r in csv.DictReader(f)]

    def keep_until(self, step: int) -> None:
        """Drop evaluations after ``step`` (the resumed checkpoint's): the resumed run makes them again."""
        self.rows = [r for r in self.rows if r[0] <= step]
        self._write()

    def add(self, step: int, score: float) -> None:
        self.rows.append((step, score))
        self._write()

    def _write(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["step", "score"])
            w.writerows(self.rows)
        tmp.replace(self.path)

    def steps_to(self, target: float, budget: int) -> int:
        """The env step of the first evaluation at or above ``target``; ``budget + 1`` where none reached it."""
        return next((s for s, score in self.rows if score >= target), budget + 1)


def write_hydra_files(run_dir: Path, cfg, overrides: list[str]) -> None:
    """The ``.hydra/`` files train.py would have written, so that the folder is a train.py run folder."""
    hydra_dir = Path(run_dir) / ".hydra"
    hydra_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, hydra_dir / "config.yaml", resolve=True)
    OmegaConf.save(OmegaConf.create(list(overrides)), hydra_dir / "overrides.yaml")


def final_value(result: dict) -> float:
    value = float(result["final_score_mean"])
    if not math.isfinite(value):
        raise ConfigError(f"the trial's final score is {value}")
    return value
