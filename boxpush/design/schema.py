"""Typed, validated settings of a design search (``conf/design_search.yaml`` and ``conf/design/*.yaml``, where each
key is documented). No optuna or torch here, so that composing and ``design.py --help`` stay fast."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from omegaconf import MISSING

from ..errors import require

PARAM_TYPES = ("float", "int", "categorical")
OBJECTIVES = ("score", "score_and_steps")
SAMPLERS = ("tpe", "random")
PRUNERS = ("median", "none")


@dataclass
class ParamSpec:
    """One axis of the search space: a train.py config key and the values it may take."""

    type: str = "float"
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: list[Any] | None = None

    def check(self, key: str) -> None:
        where = f"design.params.{key}"
        require(self.type in PARAM_TYPES, f"{where}.type must be one of {', '.join(PARAM_TYPES)}, got {self.type!r}")
        if self.type == "categorical":
            require(bool(self.choices), f"{where}: a categorical axis needs a non-empty list of choices")
            require(
                self.low is None and self.high is None and self.step is None and not self.log,
                f"{where}: a categorical axis takes choices only (no low, high, step or log)",
            )
            require(len(set(map(repr, self.choices))) == len(self.choices), f"{where}: choices repeat a value")
            require(
                all(c is None or isinstance(c, (str, int, float, bool)) for c in self.choices),
                f"{where}: choices must be numbers, strings, booleans or null (Optuna stores them as such)",
            )
            return
        require(
            self.choices is None, f"{where}: choices are for type=categorical; a {self.type} axis takes low and high"
        )
        require(self.low is not None and self.high is not None, f"{where} needs both low and high")
        require(math.isfinite(self.low) and math.isfinite(self.high), f"{where}: low and high must be finite numbers")
        require(self.low < self.high, f"{where}: empty or inverted range (low={self.low}, high={self.high})")
        if self.type == "int":
            require(
                float(self.low).is_integer() and float(self.high).is_integer(),
                f"{where}: an int axis needs whole low and high, got {self.low} and {self.high}",
            )
        require(not self.log or self.low > 0, f"{where}: a log-scale range must be above 0, got low={self.low}")
        require(not (self.log and self.step is not None), f"{where}: a log-scale range takes no step")
        if self.step is not None:
            require(self.step > 0, f"{where}.step must be > 0, got {self.step}")
            require(self.type != "int" or float(self.step).is_integer(), f"{where}.step must be whole on an int axis")

    def admits(self, value) -> bool:
        """Whether ``value`` lies on this axis (a baseline trial's value)."""
        if self.type == "categorical":
            return value in self.choices
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        return self.low <= value <= self.high and (self.type != "int" or float(value).is_integer())

    def ends(self) -> list[Any]:
        """The values at the range's ends (every choice of a categorical axis): validated before the first trial."""
        if self.type == "categorical":
            return list(self.choices)
        cast = int if self.type == "int" else float
        return [cast(self.low), cast(self.high)]


@dataclass
class DesignConfig:
    """A design search: which train.py runs its trials are, what it varies, what it optimises, where it is kept.
    No defaults here: each preset in ``conf/design/`` sets every key (the one place they are defined and
    documented), and a preset that leaves one out fails at start-up naming it."""

    study: str = MISSING
    storage: str = MISSING
    trials: int = MISSING
    objective: str = MISSING
    target_score: float = MISSING
    train_overrides: list[str] = MISSING
    params: dict[str, ParamSpec] = MISSING
    baseline: dict[str, Any] = MISSING
    seed: int = MISSING
    sampler: str = MISSING
    startup_trials: int = MISSING
    pruner: str = MISSING
    pruner_startup_trials: int = MISSING
    pruner_warmup_steps: int = MISSING
    max_retries: int = MISSING
    heartbeat_s: float = MISSING
    stale_after_s: float = MISSING
    keep_checkpoints: bool = MISSING

    def __post_init__(self) -> None:
        require(
            bool(self.study) and all(c.isalnum() or c in "-_." for c in self.study),
            f"design.study must be a name of letters, digits, '-', '_' and '.', got {self.study!r}",
        )
        require(bool(self.storage), "design.storage must be sqlite, journal, journal:<file> or a database URL")
        require(self.trials >= 1, f"design.trials must be >= 1, got {self.trials}")
        require(
            self.objective in OBJECTIVES,
            f"design.objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}",
        )
        require(math.isfinite(self.target_score), f"design.target_score must be finite, got {self.target_score}")
        require(bool(self.params), "design.params is empty: a search needs at least one axis")
        for key, spec in self.params.items():
            spec.check(key)
        for key, value in self.baseline.items():
            require(key in self.params, f"design.baseline sets {key}, which design.params does not search")
            require(self.params[key].admits(value), f"design.baseline: {key}={value!r} is outside its axis")
        for o in self.train_overrides:
            require("=" in o, f"design.train_overrides: {o!r} is not a key=value override")
            key = o.split("=", 1)[0].lstrip("+~")
            require(
                key not in ("seed", "name") and not key.startswith("hydra"),
                f"design.train_overrides sets {key}: the search sets each trial's seed, name and run folder itself",
            )
            require(key not in self.params, f"design.train_overrides sets {key}, which design.params searches")
        require(self.sampler in SAMPLERS, f"design.sampler must be one of {', '.join(SAMPLERS)}, got {self.sampler!r}")
        require(self.startup_trials >= 0, f"design.startup_trials must be >= 0, got {self.startup_trials}")
        require(self.pruner in PRUNERS, f"design.pruner must be one of {', '.join(PRUNERS)}, got {self.pruner!r}")
        require(
            self.pruner == "none" or self.objective == "score",
            "design.pruner: Optuna prunes single-objective studies only; use design.pruner=none with "
            "objective=score_and_steps",
        )
        require(self.pruner_startup_trials >= 0, "design.pruner_startup_trials must be >= 0")
        require(self.pruner_warmup_steps >= 0, "design.pruner_warmup_steps must be >= 0")
        require(self.max_retries >= 0, f"design.max_retries must be >= 0, got {self.max_retries}")
        require(self.heartbeat_s > 0, f"design.heartbeat_s must be > 0, got {self.heartbeat_s}")
        require(
            self.stale_after_s > 2 * self.heartbeat_s,
            f"design.stale_after_s ({self.stale_after_s}) must exceed two heartbeats ({2 * self.heartbeat_s})",
        )
        require(0 <= self.seed < 2**32, f"design.seed must be in [0, 2**32), got {self.seed}")


@dataclass
class DesignSearchConfig:
    """What ``design.py`` composes: the search and this worker's number (``-m worker=0,1``: two workers)."""

    design: DesignConfig  # no default: a DesignConfig without axes is not a search
    worker: int = 0

    def __post_init__(self) -> None:
        require(self.worker >= 0, f"worker must be >= 0, got {self.worker}")
