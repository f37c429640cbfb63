"""``branch_from``: a new run continues another run's checkpoint in full (weights, optimizer state, frame and
update counts, RNG state) under its own config, in its own folder; refusals come before anything is written."""

import shutil
from pathlib import Path

import pytest
import torch

from laqbl_rl.training import ConfigError, from_dict, save_checkpoint, train
from laqbl_rl.training.checkpoint import load_policy_for_eval

#: synchronous collection: an asynchronous collector's weight updates race its collection, so two resumes of one
#: checkpoint would differ there
TINY = {"env": {"num_envs": 8},
        "collector": {"frames_per_batch": 1024, "total_frames": 1024, "async_collection": False},
        "logger": {"progress_bar": False, "checkpoint_interval": 1}}


def _cfg(log_dir: Path, name: str, frames: int, **top):
    return from_dict({**TINY, **top, "collector": {**TINY["collector"], "total_frames": frames},
                      "logger": {**TINY["logger"], "log_dir": str(log_dir), "exp_name": name}})


def _ckpt(log_dir: Path, name: str) -> dict:
    return torch.load(log_dir / name / "checkpoint.pt", map_location="cpu", weights_only=False)


def _same_models(a: dict, b: dict) -> bool:
    return a["models"].keys() == b["models"].keys() and all(torch.equal(a["models"][k], b["models"][k])
                                                            for k in a["models"])


def _adam_steps(state: dict) -> set[int]:
    return {int(s["step"]) for opt in state["optimizers"].values() for s in opt["state"].values()}


@pytest.fixture(scope="module")
def trunk(tmp_path_factory):
    """A source run ``a``: its checkpoint after one update (copied aside as the trunk), then resumed to two and
    three updates (the checkpoints a branch with the source's config must reproduce)."""
    log_dir = tmp_path_factory.mktemp("branch")
    train(_cfg(log_dir, "a", 1024))
    shutil.copy(log_dir / "a" / "checkpoint.pt", log_dir / "trunk.pt")
    train(_cfg(log_dir, "a", 2048, resume=True))
    a2 = _ckpt(log_dir, "a")
    train(_cfg(log_dir, "a", 3072, resume=True))
    return log_dir, a2, _ckpt(log_dir, "a")


def test_a_branch_with_the_sources_config_trains_as_the_source_resumed(trunk):
    log_dir, a2, a3 = trunk
    train(_cfg(log_dir, "b", 2048, branch_from=str(log_dir / "trunk.pt")))
    b2 = _ckpt(log_dir, "b")
    assert (b2["frames"], b2["updates"]) == (2048, 2)
    assert _same_models(b2, a2) and _adam_steps(b2) == _adam_steps(a2)
    # the branch's own folder: its logs start after the trunk's frames, its config names the trunk
    loss_rows = (log_dir / "b" / "logs" / "scalars" / "action" / "loss_objective.csv").read_text().split()
    assert [int(r.split(",")[0]) for r in loss_rows] == [2048]
    assert (log_dir / "b" / "config.json").read_text().count("trunk.pt") == 1
    # resuming the branch continues its own checkpoint, not the trunk (changed meanwhile)
    src = torch.load(log_dir / "trunk.pt", map_location="cpu", weights_only=False)
    save_checkpoint(log_dir / "trunk.pt", {**src, "models": {k: v + 1.0 if v.is_floating_point() else v
                                                              for k, v in src["models"].items()}})
    try:
        train(_cfg(log_dir, "b", 3072, branch_from=str(log_dir / "trunk.pt"), resume=True))
    finally:
        save_checkpoint(log_dir / "trunk.pt", src)
    b3 = _ckpt(log_dir, "b")
    assert (b3["frames"], b3["updates"]) == (3072, 3) and _same_models(b3, a3)


def test_a_branch_keeps_the_optimizer_state_under_a_changed_setting(trunk):
    """With lr 0 the branch's weights stay the trunk's (the branch's optim.lr, not the checkpoint's, steps) while
    Adam's step counts go on from the trunk's: the optimizer state was continued, not started fresh (a warm start
    with ``init_from`` starts them at 0)."""
    log_dir, a2, _ = trunk
    src = torch.load(log_dir / "trunk.pt", map_location="cpu", weights_only=False)
    train(_cfg(log_dir, "lr0", 2048, branch_from=str(log_dir / "trunk.pt"), optim={"lr": 0.0}))
    lr0 = _ckpt(log_dir, "lr0")
    assert _same_models(lr0, src) and not _same_models(lr0, a2)
    assert _adam_steps(lr0) == _adam_steps(a2) and min(_adam_steps(lr0)) > max(_adam_steps(src))
    train(_cfg(log_dir, "warm", 1024, init_from=str(log_dir / "trunk.pt"), optim={"lr": 0.0}))
    assert _adam_steps(_ckpt(log_dir, "warm")) == _adam_steps(src)  # fresh: one update's steps, as the trunk's


@pytest.mark.parametrize(("top", "frames", "message"), [
    ({"model": {"top_branch_feature": True}}, 2048, "model.top_branch_feature: checkpoint False, this run True"),
    # a setting a warm start may switch on is refused here: the optimizer state has no entry for its weights
    ({"model": {"belief_confidence": True}}, 2048, "model.belief_confidence: checkpoint False, this run True"),
    ({"method": "ltl2action"}, 2048, "method: checkpoint 'ours', this run 'ltl2action'"),
    ({"optim": {"name": "sgd"}}, 2048, "optim.name: checkpoint 'adam', this run 'sgd'"),
    ({}, 1024, "is at 1024 frames, and collector.total_frames=1024 is not beyond it"),
])
def test_a_branch_that_cannot_continue_the_checkpoint_is_refused_before_its_folder_exists(trunk, top, frames,
                                                                                         message):
    log_dir, _, _ = trunk
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        train(_cfg(log_dir, "refused", frames, branch_from=str(log_dir / "trunk.pt"), **top))
    assert not (log_dir / "refused").exists()


def test_a_missing_source_is_refused_when_a_run_starts_and_not_needed_after(tmp_path, trunk):
    """A missing ``branch_from`` file is refused before the run's folder exists; once the run has its own
    checkpoint, its source may be gone: the run resumes, and its checkpoint evaluates."""
    log_dir, _, a3 = trunk
    with pytest.raises(ConfigError, match="branch_from=.*no such checkpoint file"):
        train(_cfg(tmp_path, "x", 2048, branch_from=str(tmp_path / "missing.pt")))
    assert not (tmp_path / "x").exists()
    with pytest.raises(ConfigError, match="init_from and branch_from both set"):
        _cfg(tmp_path, "x", 2048, branch_from=str(log_dir / "trunk.pt"), init_from=str(log_dir / "trunk.pt"))
    source = tmp_path / "source.pt"
    shutil.copy(log_dir / "trunk.pt", source)
    train(_cfg(tmp_path, "gone", 2048, branch_from=str(source)))
    source.unlink()
    train(_cfg(tmp_path, "gone", 3072, branch_from=str(source), resume=True))
    assert _same_models(_ckpt(tmp_path, "gone"), a3)
    _, _, info = load_policy_for_eval(tmp_path / "gone" / "checkpoint.pt", "grid", 2, seed=10000)
    assert info["settings"]["map_seed"] == from_dict(TINY).training_map_seed
