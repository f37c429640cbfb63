"""Smoke trainings of every method (``make smoke``; CI runs them through ``make test``).

Two batches of 1024 frames (8 envs x 128 steps) per method: the returned loss terms are finite for
every actor the method trains, the CSV logs hold a row per update, and the checkpoint written at each
update reads back with the frame count.
"""

import csv
import math
from pathlib import Path

import pytest

from laqbl_rl.training import from_dict, load_checkpoint, train

FRAMES_PER_BATCH = 1024
TOTAL_FRAMES = 2 * FRAMES_PER_BATCH
LOSS_TERMS = ("loss_objective", "loss_critic", "loss_entropy")
# the actors (action keys) each method trains: ours / ltl2action learn a query policy too
ACTORS = {"ours": ("action", "query"), "ltl2action": ("action", "query"),
          "regular_query": ("action",), "query_action": ("action",)}


def _rows(path: Path) -> list[tuple[int, float]]:
    with open(path, newline="") as f:
        return [(int(step), float(value)) for step, value in csv.reader(f)]


@pytest.mark.parametrize("method", list(ACTORS))
def test_smoke_training(method, tmp_path):
    cfg = from_dict({"method": method, "env": {"num_envs": 8},
                     "collector": {"frames_per_batch": FRAMES_PER_BATCH, "total_frames": TOTAL_FRAMES},
                     "logger": {"log_dir": str(tmp_path), "progress_bar": False, "checkpoint_interval": 1}})
    metrics = train(cfg)

    # -- the returned metrics: the last update's, with finite losses for exactly this method's actors --
    assert metrics["frames"] == TOTAL_FRAMES
    for actor in ACTORS[method]:
        for term in LOSS_TERMS:
            key = f"{actor}/{term}"
            assert key in metrics, f"{method}: no {key} in {sorted(metrics)}"
            assert math.isfinite(metrics[key]), f"{method}: {key} = {metrics[key]}"
        assert math.isfinite(metrics[f"{actor}/grad_norm"])
    if "query" not in ACTORS[method]:
        assert not [k for k in metrics if k.startswith("query/")], f"{method} has no query actor"
    assert metrics["train/episodes"] >= 0

    # -- CSV logs: one row per update (steps = frames) for the episode count and every loss key -------
    scalars = tmp_path / cfg.run_name / "logs" / "scalars"
    assert scalars.is_dir(), f"no CSV logs under {scalars}"
    steps = [FRAMES_PER_BATCH, TOTAL_FRAMES]
    episodes = _rows(scalars / "train" / "episodes.csv")
    assert [s for s, _ in episodes] == steps
    assert all(v >= 0 for _, v in episodes)
    if (scalars / "return_mean.csv").exists():  # logged only for batches in which episodes ended
        assert all(s in steps and math.isfinite(v) for s, v in _rows(scalars / "return_mean.csv"))
    for actor in ACTORS[method]:
        for term in LOSS_TERMS:
            rows = _rows(scalars / actor / f"{term}.csv")
            assert [s for s, _ in rows] == steps, f"{actor}/{term}: {rows}"
            assert all(math.isfinite(v) for _, v in rows)
            assert rows[-1][1] == pytest.approx(metrics[f"{actor}/{term}"])
    assert (scalars / "query").exists() == ("query" in ACTORS[method])

    # -- the checkpoint ------------------------------------------------------------------------------
    ckpt = tmp_path / cfg.run_name / "checkpoint.pt"
    assert ckpt.is_file()
    state = load_checkpoint(ckpt)
    assert state["frames"] == TOTAL_FRAMES
    assert state["updates"] == 2
    assert state["config"]["method"] == method
    assert set(state["optimizers"]) == set(ACTORS[method])
    assert [p.name for p in ckpt.parent.iterdir() if p.name.endswith(".tmp")] == []
