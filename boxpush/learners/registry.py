"""The learner algorithms by name (``algo=<name>``): each name's config schema and learner class.

A new algorithm is a config dataclass (a subclass of :class:`AlgoConfig` whose ``name`` default is its
name), a learner with :class:`IQLearners`' interface, a line here and ``conf/algo/<name>.yaml``.
"""

from __future__ import annotations

import torch

from .iql import AlgoConfig, IQLConfig, IQLearners
from .joint import JointQLearners, QMIXConfig, VDNConfig

ALGORITHMS: dict[str, tuple[type[AlgoConfig], type[IQLearners]]] = {
    "iql": (IQLConfig, IQLearners),
    "vdn": (VDNConfig, JointQLearners),
    "qmix": (QMIXConfig, JointQLearners),
}


def make_learners(cfg: AlgoConfig, group_shape: tuple[int, int], obs_size: int,
                  generator: torch.Generator | None = None) -> IQLearners:
    """The learners of ``cfg``'s algorithm for a group ``(S, n)``."""
    schema, learners = ALGORITHMS[cfg.name]
    if not isinstance(cfg, schema):
        raise TypeError(f"algo.name {cfg.name!r} needs a {schema.__name__}, got a {type(cfg).__name__}")
    return learners(cfg, group_shape, obs_size, generator)
