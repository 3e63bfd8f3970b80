"""Search designs (reward weights, team sizes, learner settings) with a persistent Optuna study.

    python design.py design=reward                     # one worker on this machine; run again to resume
    python design.py -m design=reward worker=0,1       # two workers on one study, side by side (joblib)
    python design.py -m design=reward worker=0,1 hydra/launcher=slurm design.storage=journal
    python -m boxpush.design report outputs/design/reward_n8.db   # tables and figures of a study

Every trial is a train.py run folder under outputs/design/<study>/trials/; see docs/design_search.md.
"""

import hydra
from omegaconf import DictConfig

from boxpush import cli
from boxpush.config import register

register()


@hydra.main(config_path="conf", config_name="design_search", version_base="1.3")
def main(cfg: DictConfig):
    from boxpush.design.entry import search_from_hydra

    return search_from_hydra(cfg)


if __name__ == "__main__":
    cli.run(main)  # a configuration error: one line, exit 2
