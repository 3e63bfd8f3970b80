"""The typed schema of ``conf/``: registered with Hydra's ConfigStore as ``run_schema``.

``conf/config.yaml`` lists ``run_schema`` first in its defaults, so every YAML group merges onto these
dataclasses: an unknown key or a wrong type fails at composition with Hydra's message naming the key.
:func:`to_run_config` then builds the dataclasses, whose ``__post_init__`` checks every range.
The schemas live beside what they configure; this module only gathers them.
"""

from __future__ import annotations

import secrets

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .env.schema import ConfigError, EnvConfig, RewardConfig
from .evaluation.transfer import TransferConfig
from .learners.iql import AlgoConfig
from .learners.registry import ALGORITHMS
from .training.trainer import RunConfig, TrainConfig

__all__ = ["AlgoConfig", "ConfigError", "EnvConfig", "RewardConfig", "RunConfig", "TrainConfig", "register", "to_run_config"]


def register() -> None:
    cs = ConfigStore.instance()
    cs.store(name="run_schema", node=RunConfig)
    cs.store(name="transfer_schema", node=TransferConfig)
    for name, (schema, _) in ALGORITHMS.items():  # conf/algo/<name>.yaml lists <name>_schema in its defaults
        cs.store(group="algo", name=f"{name}_schema", node=schema)
    # A short random token for folder names, drawn once per launch: cached resolvers are copied from the
    # launching config into every job's config by Hydra, so all jobs of a sweep agree on it.
    OmegaConf.register_new_resolver("boxpush_token", lambda: secrets.token_hex(2), use_cache=True, replace=True)


def to_run_config(cfg: DictConfig) -> RunConfig:
    """The validated dataclass of a composed config (raises ConfigError naming the bad key)."""
    try:
        run = OmegaConf.to_object(cfg)
    except ConfigError:
        raise
    except OmegaConfBaseException as exc:  # omegaconf's own validation errors (types, missing values); a bug keeps its traceback
        raise ConfigError(str(exc).splitlines()[0]) from exc
    if not isinstance(run, RunConfig):
        raise ConfigError("the configuration does not use the run schema (conf/config.yaml must list run_schema first)")
    return run
