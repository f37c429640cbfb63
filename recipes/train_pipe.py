"""Train LAQBL (or a baseline) on the piping-inspection task: ``python recipes/train_pipe.py [key=value ...]``.

The config is ``recipes/config_pipe.yaml``; the loop is :func:`laqbl_rl.training.train`. The env renders with
ManiSkill3/SAPIEN (``make setup-pipe`` installs the [pipe] extra and a Vulkan driver); with
``env.render=live env.num_workers=N`` it spawns N render processes, hence the ``__main__`` guard.
"""

import hydra
from omegaconf import DictConfig, OmegaConf

from laqbl_rl.training import from_dict, train


@hydra.main(config_path=".", config_name="config_pipe", version_base="1.3")
def main(cfg: DictConfig) -> None:
    config = from_dict(OmegaConf.to_container(cfg, resolve=True))
    print(OmegaConf.to_yaml(cfg))
    train(config)


if __name__ == "__main__":
    main()
