"""Forward+backward time of the belief-LTL embedding (paper Eq. 4) on a PPO-minibatch-shaped batch.

Compares :class:`laqbl_rl.models.BeliefLTLEmbedding` (one R-GCN pass over the batch's UNIQUE formula
graphs, then an ``index_add`` with the belief weights) with

* ``per-slot batched``: one R-GCN pass over every filled (sample, slot) graph, no deduplication;
* ``per-slot loop``: the naive reference, one R-GCN call per filled slot.

and times the deduplication itself: :func:`~laqbl_rl.models.unique_graphs` (rows grouped by a checked
64-bit hash) against its ``by="sort"``, the row sort ``torch.unique(dim=0)`` it replaced, on the same rows.

Default batch: 256 samples x K=8 slots x N=64 nodes, 1..8 filled slots per sample, formulas drawn
from ~30 distinct ones (grid tasks of Sec. VI.B.1 and their progressions), as in one PPO minibatch.

    .venv/bin/python benchmarks/bench_models.py [--samples 256] [--k 8] [--unique 30] [--threads 2]
"""

from __future__ import annotations

import argparse
import random
import statistics
import time

import torch
from tensordict import TensorDict

from laqbl_rl import keys
from laqbl_rl.graphs import FormulaGraphEncoder, to_pyg_batch
from laqbl_rl.ltl import progress
from laqbl_rl.ltl.samplers import make_sampler
from laqbl_rl.models import BELIEF_KEYS, BeliefLTLEmbedding, make_laqbl_policies, unique_graphs

PROPS = tuple("abcdefghijkl")


def formula_pool(n: int, seed: int = 0):
    """``n`` distinct formulas: sampled grid tasks, each possibly progressed by a few random events."""
    rng, sampler, pool = random.Random(seed), make_sampler("grid", PROPS), {}
    while len(pool) < n:
        f = sampler(rng).formula
        for _ in range(rng.randint(0, 3)):
            g = progress(f, {rng.choice(PROPS)})
            if g.op in ("true", "false"):
                break
            f = g
        pool[f] = None
    return list(pool)


def make_batch(samples: int, k: int, n: int, unique: int, seed: int = 0):
    enc = FormulaGraphEncoder(PROPS, max_nodes=n)
    pool = enc.encode_batch(formula_pool(unique, seed))
    g = torch.Generator().manual_seed(seed)
    idx = torch.randint(0, unique, (samples, k), generator=g)
    mask = torch.arange(k).expand(samples, k) < torch.randint(1, k + 1, (samples, 1), generator=g)
    tokens, parents, edge_types = (t[idx].clone() for t in pool)
    tokens[~mask], parents[~mask], edge_types[~mask] = 0, -1, 0
    weights = torch.rand(samples, k, generator=g) * mask
    return enc.vocabulary.size, (tokens, parents, edge_types, weights / weights.sum(-1, keepdim=True), mask)


def per_slot_batched(emb, tokens, parents, edge_types, weights, mask):
    k, n = weights.shape[-1], tokens.shape[-1]
    slots = mask.reshape(-1).nonzero().squeeze(-1)
    x = emb.root_features(*(t.reshape(-1, n)[slots] for t in (tokens, parents, edge_types)))
    pooled = torch.zeros(weights.shape[0], x.shape[-1]).index_add(
        0, slots // k, x * weights.reshape(-1)[slots].unsqueeze(-1)
    )
    return emb.readout(pooled)


def per_slot_loop(emb, tokens, parents, edge_types, weights, mask):
    out = []
    for s in range(weights.shape[0]):
        acc = torch.zeros(emb.gnn.out_features)
        for j in mask[s].nonzero().flatten().tolist():
            graph = to_pyg_batch(tokens[s, j][None], parents[s, j][None], edge_types[s, j][None])
            acc = acc + weights[s, j] * emb.gnn(graph)[0]
        out.append(emb.readout(acc))
    return torch.stack(out)


def time_calls(fn, args, repeats: int) -> float:
    """Median seconds of one call over ``repeats`` rounds of 20 calls."""
    fn(*args)
    rounds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(20):
            fn(*args)
        rounds.append((time.perf_counter() - t0) / 20)
    return statistics.median(rounds)


def time_fwd_bwd(fn, module, batch, repeats: int, warmup: int = 3) -> tuple[float, torch.Tensor]:
    times = []
    for i in range(warmup + repeats):
        module.zero_grad()
        t0 = time.perf_counter()
        out = fn(*batch)
        out.square().sum().backward()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    return statistics.median(times), out.detach()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--k", type=int, default=8)
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--unique", type=int, default=30)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--loop-repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    vocab, batch = make_batch(args.samples, args.k, args.n, args.unique)
    emb = BeliefLTLEmbedding(vocab)
    filled = int(batch[-1].sum())
    print(f"batch: {args.samples} samples x K={args.k} x N={args.n}, {filled} filled slots, "
          f"{args.unique} unique formulas, torch threads {args.threads}")  # fmt: skip

    t_dedup, ref = time_fwd_bwd(emb, emb, batch, args.repeats)
    t_batched, out_b = time_fwd_bwd(lambda *b: per_slot_batched(emb, *b), emb, batch, args.repeats)
    t_loop, out_l = time_fwd_bwd(lambda *b: per_slot_loop(emb, *b), emb, batch, args.loop_repeats, warmup=0)
    for name, out in (("per-slot batched", out_b), ("per-slot loop", out_l)):
        err = (out - ref).abs().max().item()
        assert err < 1e-4, f"{name} differs from the dedup embedding by {err}"
    print(f"{'method':<28}{'fwd+bwd ms':>12}{'vs dedup':>10}")
    for name, t in (("dedup (BeliefLTLEmbedding)", t_dedup), ("per-slot batched", t_batched),
                    ("per-slot loop (naive)", t_loop)):  # fmt: skip
        print(f"{name:<28}{t * 1e3:>12.1f}{t / t_dedup:>9.1f}x")

    rows = [t.reshape(-1, args.n)[batch[-1].reshape(-1)] for t in batch[:3]]
    assert unique_graphs(*rows)[0].shape[0] == unique_graphs(*rows, by="sort")[0].shape[0]
    t_hash = time_calls(unique_graphs, rows, 7)
    t_sort = time_calls(lambda *r: unique_graphs(*r, by="sort"), rows, 7)
    print(f"{'dedup: hash (unique_graphs)':<28}{t_hash * 1e3:>12.2f}   row sort torch.unique(dim=0) "
          f"{t_sort * 1e3:.2f} ms ({t_sort / t_hash:.1f}x)")

    nets = make_laqbl_policies(vocab, state="grid")
    obs = (torch.rand(args.samples, 13, 7, 7) < 0.1).float()
    td = TensorDict({keys.OBSERVATION: obs, **dict(zip(BELIEF_KEYS, batch))}, batch_size=[args.samples])

    def actor_critic(*_):  # one PPO minibatch through pi^a and its critic (trunk evaluated twice)
        out = nets.action_actor(td.copy())
        return torch.cat([out["action_log_prob"][:, None], nets.action_critic(td.copy())["action_value"]], -1)

    module = torch.nn.ModuleList([nets.action_actor, nets.action_critic])
    t_ac, _ = time_fwd_bwd(actor_critic, module, (), args.repeats)
    print(f"{'action actor+critic (grid)':<28}{t_ac * 1e3:>12.1f}")


if __name__ == "__main__":
    main()
