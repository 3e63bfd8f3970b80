"""Typed, validated settings of the world (``conf/env/``) and of the reward (``conf/reward/``).

Hydra merges each YAML onto these dataclasses, so an unknown key or a wrong type fails at composition;
``__post_init__`` checks ranges, so a bad value fails at start-up with one line naming the key.
The defaults equal the YAML files' (tests/test_config.py), where each is documented; the choices the paper
leaves open are explained in docs/choices.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError, require

REWARDS_DIR = Path(__file__).resolve().parents[2] / "conf" / "reward"  # the presets: one YAML file each

OBS_SCALARS = ("alpha", "beta", "omega", "v")  # the scalars the state can hold after the sensor's one-hots
OBS_LAYOUT_KEYS = (
    "obs_size",
    "n_sectors",
    "obs_scalars",
    "sensor_range",
    "angular_velocity_scale_deg",
    "velocity_scale",
)


@dataclass
class EnvConfig:
    n_agents: int = 8
    arena_size: float = 800.0
    impulse: float = 1.0
    step_seconds: float = 1.0
    substeps: int = 10
    sensor_range: float = 200.0
    n_sectors: int = 24
    obs_scalars: list[str] = dataclasses.field(default_factory=lambda: list(OBS_SCALARS))
    on_wall: str = "end"
    max_steps: int = 150
    angular_velocity_scale_deg: float = 10.0
    velocity_scale: float = 100.0

    def __post_init__(self) -> None:
        require(self.n_agents >= 1, f"env.n_agents must be >= 1, got {self.n_agents}")
        require(self.arena_size > 0, f"env.arena_size must be positive, got {self.arena_size}")
        require(self.impulse > 0, f"env.impulse must be positive, got {self.impulse}")
        require(self.step_seconds > 0, f"env.step_seconds must be positive, got {self.step_seconds}")
        require(self.substeps >= 1, f"env.substeps must be >= 1, got {self.substeps}")
        require(self.sensor_range > 0, f"env.sensor_range must be positive, got {self.sensor_range}")
        require(
            3 <= self.n_sectors <= 62,
            f"env.n_sectors must be in 3..62 (the sensor packs sectors into int64 bit masks), got {self.n_sectors}",
        )
        unknown = [x for x in self.obs_scalars if x not in OBS_SCALARS]
        require(
            not unknown and len(set(self.obs_scalars)) == len(self.obs_scalars),
            f"env.obs_scalars must list each of {', '.join(OBS_SCALARS)} at most once, got {list(self.obs_scalars)}",
        )
        require(self.on_wall in ("end", "continue"), f"env.on_wall must be 'end' or 'continue', got {self.on_wall!r}")
        require(self.max_steps >= 1, f"env.max_steps must be >= 1, got {self.max_steps}")
        require(self.angular_velocity_scale_deg > 0, "env.angular_velocity_scale_deg must be positive")
        require(self.velocity_scale > 0, "env.velocity_scale must be positive")

    # The observation layout is defined here and only here: 3 one-hot classes per sector, then the values of
    # obs_scalars in its order (env/sensing.py fills them by name; a trained network records obs_layout() and
    # transfer compares it).
    @property
    def obs_size(self) -> int:
        return 3 * self.n_sectors + len(self.obs_scalars)

    def obs_layout(self) -> dict:
        """What a trained network's inputs depend on (recorded with it; evaluate.py refuses to mix layouts)."""
        return {**{k: getattr(self, k) for k in OBS_LAYOUT_KEYS}, "obs_scalars": list(self.obs_scalars)}


def recorded_env(record: dict) -> dict:
    """An env config, world or observation layout as a file records it, in today's keys. Files written
    before ``obs_scalars`` (the published networks, committed matrices and runs of 2026-12-21 and earlier)
    record ``include_beta``, which meant the scalars (α, β, ω, v) when true and (α, ω, v) when false."""
    if "include_beta" not in record:
        return record
    scalars = list(OBS_SCALARS) if record["include_beta"] else [x for x in OBS_SCALARS if x != "beta"]
    return {**{k: v for k, v in record.items() if k != "include_beta"}, "obs_scalars": scalars}


CREDITS = ("shared", "difference")  # how the team reward is turned into each agent's reward (env/credit.py)


@dataclass
class RewardConfig:
    distance: float = 0.02
    rotation: float = 0.1
    rotation_offset: float = 0.98
    collision: float = -10.0
    goal: float = 100.0
    potential_distance: float = 0.0
    potential_orientation: float = 0.0
    shaping_gamma: float | None = None
    credit: str = "shared"

    def __post_init__(self) -> None:
        for key, value in vars(self).items():  # (a config file's values are checked by the run schema too)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"reward.{key} must be finite, got {value}")
        require(self.distance >= 0, f"reward.distance must be >= 0, got {self.distance}")
        require(self.rotation >= 0, f"reward.rotation must be >= 0, got {self.rotation}")
        require(
            -1 <= self.rotation_offset <= 1, f"reward.rotation_offset must be in [-1, 1], got {self.rotation_offset}"
        )
        require(self.collision <= 0, f"reward.collision is a penalty and must be <= 0, got {self.collision}")
        require(self.goal >= 0, f"reward.goal must be >= 0, got {self.goal}")
        require(self.potential_distance >= 0, f"reward.potential_distance must be >= 0, got {self.potential_distance}")
        require(
            self.potential_orientation >= 0,
            f"reward.potential_orientation must be >= 0, got {self.potential_orientation}",
        )
        require(
            self.shaping_gamma is None or 0 < self.shaping_gamma <= 1,
            f"reward.shaping_gamma must be in (0, 1] or null (the learner's algo.gamma), got {self.shaping_gamma}",
        )
        require(self.credit in CREDITS, f"reward.credit must be one of {', '.join(CREDITS)}, got {self.credit!r}")

    @property
    def shaped(self) -> bool:
        """Whether a potential-based shaping term is on (then ``shaping_gamma`` must be known)."""
        return self.potential_distance > 0 or self.potential_orientation > 0

    def with_gamma(self, gamma: float) -> RewardConfig:
        """This reward with ``shaping_gamma`` set to the learner's γ where it is left null (what a run uses)."""
        if self.shaping_gamma is not None:
            return self
        return dataclasses.replace(self, shaping_gamma=float(gamma))


def reward_preset(name: str) -> RewardConfig:
    """The reward ``conf/reward/<name>.yaml`` (or a YAML file's path) as a validated :class:`RewardConfig`:
    the one definition of each preset, read as Hydra composes it (a ``defaults`` list of presets of the
    same group first, then the file's own keys)."""
    from omegaconf import OmegaConf  # the config layer's dependency anyway; only the Python API comes here

    require(
        str(name).endswith((".yaml", ".yml")) or name in reward_names(),
        f"unknown reward preset {name!r}; known: {', '.join(reward_names())} (or a .yaml file's path)",
    )
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(RewardConfig), _reward_yaml(name)))


def _reward_yaml(name: str, seen: tuple = ()):
    # Hydra's compose API would need a global initialize_config_dir (and cannot run inside a Hydra app,
    # where train.py's runs call this), so the group's defaults rule is applied here, for this one group.
    from omegaconf import OmegaConf

    path = Path(name) if str(name).endswith((".yaml", ".yml")) else REWARDS_DIR / f"{name}.yaml"
    require(path.is_file(), f"no reward preset file {path}")
    require(str(path) not in seen, f"reward presets include each other in a loop: {path}")
    node = OmegaConf.load(path)
    order = list(node.pop("defaults")) if "defaults" in node else []
    if "_self_" not in order:  # Hydra's rule: without _self_, a file's own keys come after its defaults
        order.append("_self_")
    merged = OmegaConf.create()
    for entry in order:
        merged = OmegaConf.merge(merged, node if entry == "_self_" else _reward_yaml(entry, (*seen, str(path))))
    return merged


def reward_names() -> list[str]:
    return sorted(p.stem for p in REWARDS_DIR.glob("*.yaml"))
