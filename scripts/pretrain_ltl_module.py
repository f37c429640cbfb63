"""Pretrain the belief LTL embedding's formula encoder on which propositions move a formula on.

Beyond the paper (which trains E_belief by RL only); the idea is LTL2Action's (Vaezipoor et al. 2021,
"pretraining the LTL module" on a proposition-choosing environment), done here as supervised learning,
since the answer is computable: for a formula ``psi`` of the run's task space, proposition ``p`` is
*useful* when ``prog({p}, psi)`` differs from ``psi`` and is not ``false``. For the two branches an ab
reading splits a task into, ``F (a & F g) | F (c & F i) | ...`` and ``F g | F (b & F (c & F i)) | ...``, the
useful sets differ exactly where the agent must choose (``c`` against ``g``).

Formulas: ``--tasks`` tasks of the run's task sampler (the config's env), each walked to ``true`` by
propositions drawn uniformly (probability ``--random-step``) or among the useful ones, every formula on the
way kept once, and so is each of the task's one-proposition progressions; 10% of the tasks are held out.
Model: the run's own ``BeliefLTLEmbedding`` of the action policy (the R-GCN and its linear readout ``f``)
with a linear head ``[out] -> [P]`` on ``f(x_psi)``,
binary cross-entropy per proposition, Adam. The trained R-GCN and readout are copied into every
``BeliefLTLEmbedding`` of the run's models (E^a and E^q); the head is dropped; every other weight is the
fresh initialisation of ``seed``. Writes a laqbl_rl checkpoint (frames 0) for ``init_from=``::

    .venv/bin/python scripts/pretrain_ltl_module.py +experiment=fig3b seed=0 --out runs/pretrain/fig3b_seed0.pt
    .venv/bin/python recipes/train_grid.py +experiment=fig3b seed=0 init_from=runs/pretrain/fig3b_seed0.pt

Prints one JSON line per ``--log-every`` steps (loss, held-out exact-set accuracy) and a final summary.
"""

from __future__ import annotations

import argparse
import json
import random
import time
from pathlib import Path

import torch
from torch import nn

from laqbl_rl.ltl import FALSE, TRUE, progress
from laqbl_rl.models.belief_embedding import BeliefLTLEmbedding
from laqbl_rl.training import compose_recipe, from_dict
from laqbl_rl.training.build import build_models, make_env_for
from laqbl_rl.training.checkpoint import save_checkpoint
from laqbl_rl.training.config import to_dict
from laqbl_rl.transforms import belief_transform_of

RECIPES = Path(__file__).resolve().parents[1] / "recipes"


def useful(formula, propositions) -> list[bool]:
    """``[P]``: which single propositions progress ``formula`` to something other than itself or false."""
    out = []
    for p in propositions:
        nxt = progress(formula, frozenset({p}))
        out.append(nxt is not formula and nxt is not FALSE)
    return out


def walk_formulas(task_sampler, propositions, tasks: int, random_step: float, rng: random.Random,
                  max_steps: int = 32) -> list[list]:
    """Per task, the distinct formulas met on one walk from the task to ``true`` (module docstring)."""
    out = []
    for _ in range(tasks):
        f = task_sampler(rng).formula
        # the task and each of its one-proposition progressions (the branches an ab reading splits it into);
        # a dict keeps them distinct and in order
        seen = dict.fromkeys([f] + [g for q, u in zip(propositions, useful(f, propositions)) if u
                                    for g in [progress(f, frozenset({q}))] if g is not TRUE])
        for _step in range(max_steps):
            if f is TRUE or f is FALSE:
                break
            seen.setdefault(f)
            good = [p for p, u in zip(propositions, useful(f, propositions)) if u]
            p = rng.choice(propositions) if not good or rng.random() < random_step else rng.choice(good)
            f = progress(f, frozenset({p}))
        out.append(list(seen))
    return out


def tensors(formulas, encoder, propositions):
    tok, par, edg = encoder.encode_batch(formulas)
    labels = torch.tensor([useful(f, propositions) for f in formulas], dtype=torch.float32)
    return tok, par, edg, labels


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("overrides", nargs="*", help="Hydra overrides of recipes/config_grid.yaml, as train_grid.py takes")
    p.add_argument("--out", required=True, help="checkpoint to write (must not exist)")
    p.add_argument("--tasks", type=int, default=20000)
    p.add_argument("--random-step", type=float, default=0.3)
    p.add_argument("--steps", type=int, default=3000, help="Adam steps")
    p.add_argument("--minibatch", type=int, default=256)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--log-every", type=int, default=250)
    args = p.parse_args(argv)
    if args.tasks < 10 or args.steps < 1 or args.minibatch < 1 or not args.lr > 0 or not 0 <= args.random_step <= 1:
        raise SystemExit("--tasks must be >= 10, --steps and --minibatch >= 1, --lr > 0, --random-step in [0, 1]")
    out = Path(args.out)
    if out.exists():
        raise SystemExit(f"{out} exists: pass another --out (nothing is overwritten)")

    cfg = from_dict(compose_recipe(RECIPES, "config_grid", args.overrides, job_name="pretrain_ltl"))
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    env = make_env_for(cfg, 1, cfg.seed + 77, map_seed=cfg.training_map_seed)
    progression = belief_transform_of(env, needed_by="pretrain_ltl_module.py")
    props = list(progression.propositions)
    models = build_models(cfg, env)  # built before any other draw: the same fresh weights as train_grid.py's
    embeddings = [m for m in models.modules() if isinstance(m, BeliefLTLEmbedding)]
    if not embeddings:
        raise SystemExit(f"method={cfg.method!r} builds no BeliefLTLEmbedding: nothing to pretrain")

    rng = random.Random(cfg.seed + 991)
    walks = walk_formulas(progression.task_sampler, props, args.tasks, args.random_step, rng)
    cut = len(walks) // 10
    held = list(dict.fromkeys(f for w in walks[:cut] for f in w))
    train = list(dict.fromkeys(f for w in walks[cut:] for f in w))
    tr, te = tensors(train, progression.encoder, props), tensors(held, progression.encoder, props)

    emb = embeddings[0]
    head = nn.Linear(emb.readout.out_features, len(props))
    params = list(emb.gnn.parameters()) + list(emb.readout.parameters()) + list(head.parameters())
    opt = torch.optim.Adam(params, lr=args.lr)
    loss_fn = nn.BCEWithLogitsLoss()

    def logits(t, idx):
        return head(emb.readout(emb.root_features(t[0][idx], t[1][idx], t[2][idx])))

    def held_out() -> dict:
        with torch.no_grad():
            pred = logits(te, torch.arange(te[3].shape[0])) > 0
        exact = (pred == te[3].bool()).all(-1).float().mean()
        return {"held_out_exact_set": round(float(exact), 4)}

    t0 = time.perf_counter()
    print(json.dumps({"train_formulas": len(train), "held_out_formulas": len(held), "propositions": len(props),
                      **held_out()}), flush=True)
    gen = torch.Generator().manual_seed(cfg.seed)
    for step in range(1, args.steps + 1):
        idx = torch.randint(tr[3].shape[0], (args.minibatch,), generator=gen)
        loss = loss_fn(logits(tr, idx), tr[3][idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % args.log_every == 0 or step == args.steps:
            print(json.dumps({"step": step, "loss": round(loss.item(), 5), **held_out(),
                              "time_s": round(time.perf_counter() - t0, 1)}), flush=True)
    for other in embeddings[1:]:
        other.gnn.load_state_dict(emb.gnn.state_dict())
        other.readout.load_state_dict(emb.readout.state_dict())
    summary = {"tasks": args.tasks, "random_step": args.random_step, "steps": args.steps, "lr": args.lr,
               "minibatch": args.minibatch, "embeddings": len(embeddings), **held_out()}
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, {"models": models.state_dict(), "frames": 0, "updates": 0, "config": to_dict(cfg),
                          "pretrained_ltl_module": summary})
    print(json.dumps({"wrote": str(out), **summary}), flush=True)


if __name__ == "__main__":
    main()
