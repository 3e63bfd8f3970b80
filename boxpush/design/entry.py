"""What ``design.py`` does once Hydra has composed ``conf/design_search.yaml``: validate, then be one worker."""

from __future__ import annotations

import logging
import sys

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, open_dict

from ..cli import USAGE_ERROR, error
from ..config import to_schema
from ..errors import ConfigError
from .schema import DesignSearchConfig
from .search import WorkerStopped


def to_search_config(cfg: DictConfig) -> DesignSearchConfig:
    """The validated DesignSearchConfig of a composed ``conf/design_search.yaml``."""
    return to_schema(cfg, DesignSearchConfig, "design_search_schema")


def validate(cfg: DictConfig) -> DesignSearchConfig:
    """The search config, its space composed at every end, its budget and its storage's folder checked:
    nothing is written before this passes."""
    from .storage import check_location, storage_location
    from .trial import check_space

    search = to_search_config(cfg)
    storage_location(search.design.storage, search.design.study)
    check_location(search.design.storage, search.design.study)
    check_space(search.design)
    return search


def search_from_hydra(cfg: DictConfig) -> dict:
    try:
        search = validate(cfg)  # (before torch is imported: a refused search answers at once)
        from ..training.trainer import Trainer  # noqa: F401  (imports torchrl, which sets its logger's level)
        from .search import Worker

        # torchrl logs each replay storage's shape at INFO, with raw colour codes
        logging.getLogger("torchrl").setLevel(logging.WARNING)
        return Worker(search.design, search.worker).run()
    except ConfigError as exc:
        print(error(str(exc)), file=sys.stderr)
        sys.exit(USAGE_ERROR)
    except WorkerStopped as exc:
        print(error(f"this worker stopped: {exc}"), file=sys.stderr)
        sys.exit(1)


class ValidateSearch(Callback):
    """Hydra callback: validate a multirun's search in the launching process, before any worker starts or
    the launcher writes its sweep folder; a bad search ends there with one line and exit 2."""

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        from .search import open_study

        job = config.copy()
        with open_dict(job):
            del job["hydra"]
        try:
            search = validate(job)
            open_study(search.design, worker=0)  # created here, once: workers creating one file at once collide
        except ConfigError as exc:
            print(error(str(exc)), file=sys.stderr)
            sys.exit(USAGE_ERROR)
