"""Train teams of independent dueling-DQN agents to push the box into a T.

    python train.py                                  # experiment=quick: a few minutes, visibly learns
    python train.py experiment=paper env.n_agents=8 train.n_seeds=10 reward=no_rotation
    python train.py --cfg job                        # print the composed configuration and exit

Every key is documented in conf/; see README.md.
"""

import hydra
from omegaconf import DictConfig

from boxpush import cli
from boxpush.config import register

register()


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig):
    from boxpush.training.entry import train_from_hydra

    return train_from_hydra(cfg)


if __name__ == "__main__":
    cli.run(main)  # a configuration error: one line, exit 2
