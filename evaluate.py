"""The transfer matrix N_i^j: networks trained with i agents deployed on teams of j agents.

    python evaluate.py sources=[outputs/sweeps/2026-12-13/10-00-00_ab12]
    python evaluate.py sources=[runA,runB] test_sizes=[1,2,3] noise=[0,0.1,0.3] episodes=100

Every key is documented in conf/evaluate/default.yaml; see README.md.
"""

import hydra
from omegaconf import DictConfig

from boxpush import cli
from boxpush.config import register

register()


@hydra.main(config_path="conf", config_name="transfer", version_base="1.3")
def main(cfg: DictConfig):
    from boxpush.evaluation.entry import evaluate_from_hydra

    return evaluate_from_hydra(cfg)


if __name__ == "__main__":
    cli.run(main)  # a configuration error: one line, exit 2
