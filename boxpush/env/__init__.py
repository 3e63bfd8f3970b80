"""The box-pushing world: pymunk physics, the box sensor, the paper's rewards, and the TorchRL env."""

from .boxpush_env import BoxPushEnv
from ..errors import ConfigError
from .schema import EnvConfig, RewardConfig, reward_preset

__all__ = ["BoxPushEnv", "ConfigError", "EnvConfig", "RewardConfig", "reward_preset"]
