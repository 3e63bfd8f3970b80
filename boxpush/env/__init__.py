"""The box-pushing world: the task's bodies and goal, pymunk physics, the box sensor, the paper's rewards, and
the TorchRL env.

``BoxPushEnv`` is imported on first use (PEP 562), so that the config layer, which imports
``boxpush.env.schema``, does not pay for torch and torchrl.
"""

from ..errors import ConfigError
from .schema import EnvConfig, RewardConfig, reward_preset
from .task import TaskConfig, task_preset

__all__ = ["BoxPushEnv", "ConfigError", "EnvConfig", "RewardConfig", "TaskConfig", "reward_preset", "task_preset"]


def __getattr__(name: str):
    if name == "BoxPushEnv":
        from .boxpush_env import BoxPushEnv

        return BoxPushEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
