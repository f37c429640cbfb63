"""Record (or recompute) the golden random-policy rollout of every method's grid stack.

    .venv/bin/python tests/golden/record_golden.py          # writes tests/data/golden_rollout.pt

The fixture was recorded from main at commit cca5584 (before the belief was vectorised, issue 9): the
test ``tests/test_golden.py`` recomputes the same rollout and compares it entry by entry, so a speed-up
that changes the semantics (beliefs, rewards, dones, metrics) fails there.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from laqbl_rl import keys
from laqbl_rl.envs import make_grid_env
from laqbl_rl.metrics import EpisodeMetrics

METHODS = ("ours", "ltl2action", "regular_query", "query_action")
NUM_ENVS, STEPS, SEED = 8, 400, 123
QUERY_FAILURE = (0.1, 0.0)
OUT = Path(__file__).resolve().parent.parent / "data" / "golden_rollout.pt"
# structure digest of the graph tensors: an exact integer per (step, env, slot)


def _digest(tok, par, edg):
    n = tok.shape[-1]
    w = torch.arange(1, n + 1, dtype=torch.int64) * 1_000_003
    return ((tok.long() * 7 + (par.long() + 1) * 131 + edg.long() * 17 + 3) * w).sum(-1)


@torch.no_grad()
def rollout(method: str, query_failure_prob: float) -> dict:
    torch.manual_seed(0)
    env = make_grid_env(NUM_ENVS, method, SEED, query_failure_prob=query_failure_prob)
    gen = torch.Generator().manual_seed(7)
    n_actions = 5 if method == "query_action" else 4
    metrics = EpisodeMetrics(NUM_ENVS)
    td = env.reset()
    rec = {k: [] for k in ("reward", "done", "terminated", "weights", "mask", "digest", "phase", "queried")}
    for _ in range(STEPS):
        td.set(keys.ACTION, torch.randint(0, n_actions, (NUM_ENVS,), generator=gen))
        if keys.QUERY in env.action_keys:
            td.set(keys.QUERY, torch.randint(0, 2, (NUM_ENVS,), generator=gen))
        out, td = env.step_and_maybe_reset(td)
        nxt = out.get("next")
        metrics.update(nxt)
        rec["reward"].append(nxt.get(keys.REWARD).reshape(-1).clone())
        rec["done"].append(nxt.get(keys.DONE).reshape(-1).clone())
        rec["terminated"].append(nxt.get(keys.TERMINATED).reshape(-1).clone())
        rec["weights"].append(nxt.get(keys.BELIEF_WEIGHTS).clone())
        rec["mask"].append(nxt.get(keys.BELIEF_MASK).clone())
        rec["digest"].append(_digest(nxt.get(keys.BELIEF_TOKENS), nxt.get(keys.BELIEF_PARENTS),
                                     nxt.get(keys.BELIEF_EDGE_TYPES)).remainder(2**31 - 1).int())
        rec["queried"].append(nxt.get(keys.QUERIED).reshape(-1).clone())
        if keys.PHASE in nxt.keys():
            rec["phase"].append(nxt.get(keys.PHASE).reshape(-1).clone())
    out = {k: torch.stack(v) for k, v in rec.items() if v}
    out["summary"] = {k: v for k, v in metrics.summary().items() if isinstance(v, (int, float))}
    return out


def main() -> int:
    data = {f"{m}/qf{q}": rollout(m, q) for m in METHODS for q in QUERY_FAILURE}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    torch.save(data, OUT)
    for m, d in data.items():
        print(m, d["summary"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
