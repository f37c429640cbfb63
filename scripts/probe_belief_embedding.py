"""Does the action policy's belief embedding e_b tell a 0.95/0.05 belief from a 0.5/0.5 one, across tasks?

For ``--tasks`` tasks of the grid space, the belief right after a query at the ab cell is built twice with
the project's own belief update (Eq. 2): with an Expert reading (O(a) = 0.95, O(b) = 0.05, or the
reverse) and with a Beginner one (0.5 / 0.5). Both beliefs have the same two support formulas; only the
weights differ. The checkpoint's action-policy embedding E^a maps each to e_b; a probe (logistic regression,
and a one-hidden-layer MLP) is fitted on the e_b of half of the tasks and tested on the other half: Expert
vs Beginner, and, among the Expert beliefs, which branch (a or b) the reading favoured. Chance is 50%.
The same probes on an untrained embedding (same architecture, seed 0) are the baseline.

    .venv/bin/python scripts/probe_belief_embedding.py [--checkpoint runs/.../checkpoint.pt] [--tasks 2000]
"""

from __future__ import annotations

import argparse
import json
import random

import torch

from laqbl_rl.belief import Belief
from laqbl_rl.envs.grid import GridLTLEnv
from laqbl_rl.graphs import FormulaGraphEncoder, FormulaVocabulary
from laqbl_rl.ltl.samplers import GridTaskSampler
from laqbl_rl.models import make_laqbl_policies

PROPS = GridLTLEnv.propositions


def beliefs(n: int, seed: int, k: int = 8, max_nodes: int = 64):
    """Graph tensors [2n, K, N] x3, weights and mask [2n, K], labels [2n] (1 = Expert reading)."""
    rng = random.Random(seed)
    sampler = GridTaskSampler(depth="2-4", others=PROPS[2:])
    enc = FormulaGraphEncoder(PROPS, max_nodes=max_nodes)
    a, b = frozenset("a"), frozenset("b")
    rows, labels, favours_a = [], [], []
    for _ in range(n):
        task = sampler(rng)
        hi = rng.random() < 0.5  # which of a / b the Expert favours
        for expert, ev in ((1, [(a, 0.95), (b, 0.05)] if hi else [(a, 0.05), (b, 0.95)]),
                           (0, [(a, 0.5), (b, 0.5)])):
            bel = Belief(task.formula, task.uncertain, k)
            bel.update(ev)
            rows.append(sorted(bel.formulas().items(), key=lambda t: (-t[1], str(t[0])))[:k])
            labels.append(expert)
            favours_a.append(int(hi))
    m = len(rows)
    tok = torch.zeros(m, k, max_nodes, dtype=torch.int16)
    par = torch.full((m, k, max_nodes), -1, dtype=torch.int16)
    edg = torch.zeros(m, k, max_nodes, dtype=torch.int8)
    w = torch.zeros(m, k)
    mask = torch.zeros(m, k, dtype=torch.bool)
    for i, items in enumerate(rows):
        for s, (f, p) in enumerate(items):
            enc.encode_into(f, tok[i, s], par[i, s], edg[i, s])
            w[i, s], mask[i, s] = p, True
    return tok, par, edg, w, mask, torch.tensor(labels), torch.tensor(favours_a)


def probe(e: torch.Tensor, y: torch.Tensor, steps: int = 500, hidden: int = 0) -> float:
    """Held-out accuracy of a logistic regression (``hidden`` 0) or a one-hidden-layer MLP probe on
    standardised features (first half of the tasks trains, second half tests; the two beliefs of one
    task stay on the same side).

    Why an MLP too: a 0.5/0.5 belief embeds (Eq. 4, affine readout) at the midpoint of the two Expert
    beliefs of its task (0.95/0.05 and 0.05/0.95), so no linear probe can separate it from both; the
    policy's MLP can, and so can an MLP probe."""
    n = e.shape[0] // 2
    tr, te = slice(0, n - n % 2), slice(n - n % 2, None)
    mu, sd = e[tr].mean(0), e[tr].std(0) + 1e-6
    x = (e - mu) / sd
    torch.manual_seed(0)
    lin = (torch.nn.Linear(x.shape[1], 1) if not hidden else
           torch.nn.Sequential(torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, 1)))
    opt = torch.optim.Adam(lin.parameters(), lr=0.05)
    for _ in range(steps):
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(lin(x[tr]).squeeze(-1), y[tr].float())
        loss.backward()
        opt.step()
    with torch.no_grad():
        return float(((lin(x[te]).squeeze(-1) > 0).long() == y[te]).float().mean())


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--tasks", type=int, default=2000)
    p.add_argument("--seed", type=int, default=123)
    args = p.parse_args()
    torch.set_num_threads(1)
    data = beliefs(args.tasks, args.seed)
    vocab = FormulaVocabulary(PROPS).size
    torch.manual_seed(0)
    untrained = make_laqbl_policies(vocab, state="grid").action.module[0].module.belief_embedding
    out = {}
    with torch.no_grad():
        e_untrained = untrained(*data[:5])
    ex = data[5] == 1  # the Expert beliefs: which branch does it favour (0.95/0.05 vs 0.05/0.95)?
    out["untrained_linear"] = probe(e_untrained, data[5])
    out["untrained_mlp"] = probe(e_untrained, data[5], 1000, 64)
    out["untrained_which_branch_mlp"] = probe(e_untrained[ex], data[6][ex], 1000, 64)
    if args.checkpoint:
        from laqbl_rl.training.checkpoint import load_checkpoint

        state = load_checkpoint(args.checkpoint)
        emb = make_laqbl_policies(vocab, state="grid").action.module[0].module.belief_embedding
        # the action policy's E^a (checkpoints of before and after the explicit trunk)
        mine = {k.split("belief_embedding.", 1)[1]: v for k, v in state["models"].items()
                if "belief_embedding." in k and k.startswith(("policies.action.", "action_actor."))}
        emb.load_state_dict(mine)
        with torch.no_grad():
            e_trained = emb(*data[:5])
        out["trained_linear"] = probe(e_trained, data[5])
        out["trained_mlp"] = probe(e_trained, data[5], 1000, 64)
        out["trained_which_branch_mlp"] = probe(e_trained[ex], data[6][ex], 1000, 64)
        out["frames"] = state["frames"]
    print(json.dumps({"tasks": args.tasks, "probe_accuracy": out}))


if __name__ == "__main__":
    main()
