"""Typed, validated settings of the world (``conf/env/``) and of the reward (``conf/reward/``).

Hydra merges each YAML onto these dataclasses, so an unknown key or a wrong type fails at composition;
``__post_init__`` checks ranges, so a bad value fails at start-up with one line naming the key.
The defaults equal the YAML files' (tests/test_config.py), where each is documented; the choices the paper
leaves open are explained in docs/choices.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import require

OBS_LAYOUT_KEYS = (
    "obs_size",
    "n_sectors",
    "include_beta",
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
    include_beta: bool = True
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
        require(self.on_wall in ("end", "continue"), f"env.on_wall must be 'end' or 'continue', got {self.on_wall!r}")
        require(self.max_steps >= 1, f"env.max_steps must be >= 1, got {self.max_steps}")
        require(self.angular_velocity_scale_deg > 0, "env.angular_velocity_scale_deg must be positive")
        require(self.velocity_scale > 0, "env.velocity_scale must be positive")

    # The observation layout is defined here and only here: 3 one-hot classes per sector, then these values in
    # this order (env/sensing.py fills them by name; a trained network records obs_layout() and transfer compares it).
    @property
    def obs_scalars(self) -> tuple[str, ...]:
        return ("alpha", "beta", "omega", "v") if self.include_beta else ("alpha", "omega", "v")

    @property
    def obs_size(self) -> int:
        return 3 * self.n_sectors + len(self.obs_scalars)

    def obs_layout(self) -> dict:
        """What a trained network's inputs depend on (recorded with it; evaluate.py refuses to mix layouts)."""
        return {k: getattr(self, k) for k in OBS_LAYOUT_KEYS}


@dataclass
class RewardConfig:
    distance: float = 0.02
    rotation: float = 0.1
    rotation_offset: float = 0.98
    collision: float = -10.0
    goal: float = 100.0

    def __post_init__(self) -> None:
        require(self.distance >= 0, f"reward.distance must be >= 0, got {self.distance}")
        require(self.rotation >= 0, f"reward.rotation must be >= 0, got {self.rotation}")
        require(
            -1 <= self.rotation_offset <= 1, f"reward.rotation_offset must be in [-1, 1], got {self.rotation_offset}"
        )
        require(self.collision <= 0, f"reward.collision is a penalty and must be <= 0, got {self.collision}")
        require(self.goal >= 0, f"reward.goal must be >= 0, got {self.goal}")


# Named reward presets for the Python API: the YAML files in conf/reward/ (tests/test_config.py checks them equal).
REWARD_PRESETS = {
    "full": RewardConfig(),
    "no_rotation": RewardConfig(rotation=0.0),
    "rotation_0.05": RewardConfig(rotation=0.05),
    "rotation_0.2": RewardConfig(rotation=0.2),
}


def reward_preset(name: str) -> RewardConfig:
    require(name in REWARD_PRESETS, f"unknown reward preset {name!r}; known: {', '.join(REWARD_PRESETS)}")
    p = REWARD_PRESETS[name]
    return RewardConfig(**vars(p))
