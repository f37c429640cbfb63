"""Train LAQBL (or a baseline) on the grid: ``python recipes/train_grid.py [key=value ...]``.

The config is ``recipes/config_grid.yaml``; the loop is :func:`laqbl_rl.training.train`.
"""

import hydra
from omegaconf import DictConfig, OmegaConf

from laqbl_rl.training import from_dict, train


@hydra.main(config_path=".", config_name="config_grid", version_base="1.3")
def main(cfg: DictConfig) -> None:
    config = from_dict(OmegaConf.to_container(cfg, resolve=True))
    print(OmegaConf.to_yaml(cfg))
    train(config)


if __name__ == "__main__":
    main()
