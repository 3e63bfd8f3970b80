"""The learner algorithms by name (``algo=<name>``): each name's config schema and learner class.

A new algorithm is a config dataclass in ``schema.py`` (a subclass of :class:`AlgoConfig` whose ``name``
default is its name, listed in ``SCHEMAS``), a learner with :class:`IQLearners`' interface in ``LEARNERS``
here, and ``conf/algo/<name>.yaml``. The config layer reads only ``schema.py`` (no torch to import).
"""

from __future__ import annotations

import torch

from .iql import IQLearners
from .joint import JointQLearners
from .schema import SCHEMAS, AlgoConfig

LEARNERS: dict[str, type[IQLearners]] = {"iql": IQLearners, "vdn": JointQLearners, "qmix": JointQLearners}
ALGORITHMS: dict[str, tuple[type[AlgoConfig], type[IQLearners]]] = {
    name: (SCHEMAS[name], LEARNERS[name]) for name in SCHEMAS
}


def make_learners(
    cfg: AlgoConfig, group_shape: tuple[int, int], obs_size: int, generator: torch.Generator | None = None
) -> IQLearners:
    """The learners of ``cfg``'s algorithm for a group ``(S, n)``."""
    schema, learners = ALGORITHMS[cfg.name]
    if not isinstance(cfg, schema):
        raise TypeError(f"algo.name {cfg.name!r} needs a {schema.__name__}, got a {type(cfg).__name__}")
    return learners(cfg, group_shape, obs_size, generator)
