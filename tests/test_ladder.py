"""The ladder's first rung learns (issue 8, item 4): on one task (the paper's Fig. 5 task) on one map, a short
training run of ``ours`` raises the return well above the random policy's.

The rung is ``recipes/experiment/ladder_one_task.yaml`` with the query failure of the Table I
setting switched on (0.1) and advantage normalisation as in the paper configs: a random query policy then ends
most episodes early with nothing, so what the agent gains in a few tens of thousands of frames (stop
querying empty cells, walk to the task's cells) shows in the return. The full rung (no query failure,
300k frames, the reactive choice) is a background run: README, "Experiment configs and the ladder".
"""

import csv
from pathlib import Path

import torch
from omegaconf import OmegaConf

from laqbl_rl.evaluate import evaluate
from laqbl_rl.training import from_dict, train
from laqbl_rl.training.trainer import make_env_for

RECIPES = Path(__file__).resolve().parent.parent / "recipes"
FRAMES = 64 * 1024


def _rung1(tmp_path):
    base = OmegaConf.load(RECIPES / "config_grid.yaml")
    rung = OmegaConf.load(RECIPES / "experiment" / "ladder_one_task.yaml")
    cfg = OmegaConf.merge(base, rung)
    data = OmegaConf.to_container(cfg, resolve=False)
    data.pop("hydra", None)
    data["logger"].update(log_dir=str(tmp_path), exp_name="rung1", progress_bar=False, checkpoint_interval=1000)
    data["env"].update(query_failure_prob=0.1, num_envs=8)
    data["loss"].update(normalize_advantage=True)  # as the paper configs (README, "Training")
    data["collector"].update(frames_per_batch=1024, total_frames=FRAMES, async_collection=False)  # reproducible
    return from_dict(data)


def test_first_rung_learns_above_the_random_policy(tmp_path):
    cfg = _rung1(tmp_path)
    assert cfg.env.task_sampler == "fig5"
    env = make_env_for(cfg, 50, 777, map_seed=cfg.seed)
    torch.manual_seed(0)
    random_return = evaluate(env, lambda td: env.rand_action(td), 200)["return_mean"]
    train(cfg)
    with open(tmp_path / "rung1" / "logs" / "scalars" / "return_mean.csv", newline="") as f:
        returns = [float(v) for _, v in csv.reader(f)]
    late = sum(returns[-8:]) / 8
    # measured: random 0.08, the last 8 updates 0.26 (they start at 0.05-0.10)
    assert late > max(2 * random_return, random_return + 0.1), (random_return, returns)
