"""scripts/pretrain_ltl_module.py: supervised pretraining of E_belief's R-GCN and readout on which
propositions move a formula on, written as a checkpoint that ``init_from=`` takes."""

import random

import pytest
import torch
from _scripts import load_script

from laqbl_rl.ltl import TRUE, parse, progress
from laqbl_rl.training import compose_recipe, from_dict
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import load_checkpoint

PROPS = ["a", "b", "c", "f", "g", "i", "j"]


def _script():
    return load_script("pretrain_ltl_module")


@pytest.mark.parametrize(("text", "expected"), [
    ("F (a & F g) | F (c & F i) | F (f & F j)", {"a", "c", "f"}),  # the favoured branch after reading b
    ("F g | F (b & F (c & F i)) | F (f & F j)", {"g", "b", "f"}),  # the light one: g completes it
    ("F (a & F g) | F (b & F (c & F i)) | F (f & F j)", {"a", "b", "f"}),
    ("F i", {"i"}),
])
def test_useful_marks_the_propositions_that_move_the_formula_on(text, expected):
    marks = _script().useful(parse(text), PROPS)
    assert {p for p, m in zip(PROPS, marks) if m} == expected


def test_walk_keeps_the_task_its_branches_and_a_path_to_true():
    s = _script()
    task = parse("F (a & F g) | F (b & F (c & F i)) | F (f & F j)")

    def sampler(_rng):
        return type("T", (), {"formula": task})()

    (seen,) = s.walk_formulas(sampler, PROPS, 1, random_step=0.0, rng=random.Random(0))
    assert seen[0] is task
    for q in ("a", "b", "f"):  # every one-proposition progression of the task is kept
        assert progress(task, frozenset({q})) in seen
    assert len(seen) == len(set(seen))
    assert all(f is not TRUE for f in seen)
    # with useful steps only, each kept formula after the branches is one step on from the one before
    walk = seen[4:]
    assert all(any(progress(x, frozenset({q})) is y for q in PROPS) for x, y in zip(walk, walk[1:]))


def test_main_writes_a_checkpoint_whose_embeddings_share_the_trained_module(tmp_path):
    out = tmp_path / "pre.pt"
    _script().main(["+experiment=fig3b", "seed=0", "threads=1", "--out", str(out), "--tasks", "40",
                    "--steps", "30", "--log-every", "10"])
    state = load_checkpoint(out)
    assert state["frames"] == 0 and state["config"]["method"] == "ours"
    assert state["pretrained_ltl_module"]["steps"] == 30
    models = state["models"]
    # (the state dict names each module under `policies` and again under the phase-gated `policy`)
    gnn = sorted(k for k in models if k.startswith("policies.") and k.endswith("gnn.conv.weight"))
    readout = sorted(k for k in models if k.startswith("policies.") and k.endswith("readout.weight"))
    assert len(gnn) == 2 and len(readout) == 2  # E^a and E^q
    assert torch.equal(models[gnn[0]], models[gnn[1]])
    assert torch.equal(models[readout[0]], models[readout[1]])
    # against the fresh models of the same seed: the embeddings moved, every other weight is the fresh one
    s = _script()
    cfg = from_dict(compose_recipe(s.RECIPES, "config_grid", ["+experiment=fig3b", "seed=0", "threads=1"],
                                   job_name="test"))
    torch.manual_seed(cfg.seed)
    env = make_env_for(cfg, 1, cfg.seed + 77, map_seed=cfg.seed)
    fresh = build_models(cfg, env).state_dict()
    assert fresh.keys() == models.keys()
    embedding = [k for k in fresh if ".gnn." in k or ".readout." in k]
    assert embedding and not any(torch.equal(fresh[k], models[k]) for k in gnn + readout)
    assert all(torch.equal(fresh[k], models[k]) for k in fresh if k not in embedding)
    with pytest.raises(SystemExit, match="exists"):
        _script().main(["+experiment=fig3b", "seed=0", "--out", str(out)])
