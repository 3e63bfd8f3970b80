"""The learner algorithms by name (``algo=<name>``): each name's config schema and learner class.

A new algorithm is a config dataclass in ``schema.py`` (a subclass of :class:`AlgoConfig` whose ``name``
default is its name, listed in ``SCHEMAS``), a learner with :class:`IQLearners`' interface in ``LEARNERS``
here, and ``conf/algo/<name>.yaml``. The config layer reads only ``schema.py`` (no torch to import).
"""

from __future__ import annotations

import torch

from ..errors import BoxpushError
from .iql import IQLearners
from .joint import JointQLearners
from .schema import SCHEMAS, AlgoConfig

LEARNERS: dict[str, type[IQLearners]] = {"iql": IQLearners, "vdn": JointQLearners, "qmix": JointQLearners}
ALGORITHMS: dict[str, tuple[type[AlgoConfig], type[IQLearners]]] = {
    name: (SCHEMAS[name], LEARNERS[name]) for name in SCHEMAS
}


class DeviceError(BoxpushError, RuntimeError):
    """``train.device`` names a device this machine does not have."""


def learner_device(name: str) -> torch.device:
    """``train.device`` as a torch device, checked against this machine."""
    device = torch.device(name)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise DeviceError(
                f"train.device={name}: this torch ({torch.__version__}) sees no CUDA device here; use train.device=cpu"
            )
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise DeviceError(f"train.device={name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return device


def make_learners(
    cfg: AlgoConfig,
    group_shape: tuple[int, int],
    obs_size: int,
    generator: torch.Generator | None = None,
    device: str = "cpu",
) -> IQLearners:
    """The learners of ``cfg``'s algorithm for a group ``(S, n)``, on ``device`` (``train.device``)."""
    schema, learners = ALGORITHMS[cfg.name]
    if not isinstance(cfg, schema):
        raise TypeError(f"algo.name {cfg.name!r} needs a {schema.__name__}, got a {type(cfg).__name__}")
    return learners(cfg, group_shape, obs_size, generator, device=learner_device(device))
