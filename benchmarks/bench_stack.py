"""Env steps/s of the full grid stack (method ``ours``) under a random policy, one process, and where the
time goes (base env, EventDetector, QueryTurns, BeliefProgression, TorchRL's own overhead)."""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import torch

from laqbl_rl.envs import make_grid_env


def _timed(obj, name: str, bucket: str, acc: dict):
    fn = getattr(obj, name)

    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[bucket] += time.perf_counter() - t

    setattr(obj, name, wrapper)


def bench(b: int, steps: int, method: str = "ours") -> dict:
    env = make_grid_env(b, method, seed=0)
    acc: dict[str, float] = defaultdict(float)
    base = env.base_env
    _timed(base, "_step", "base env", acc)
    _timed(base, "_reset", "base env", acc)
    for t in env.transform:
        _timed(t, "_step", type(t).__name__, acc)
        _timed(t, "_reset", type(t).__name__, acc)
    td = env.reset()
    for _ in range(20):  # warm-up
        td = env.rand_action(td)
        _, td = env.step_and_maybe_reset(td)
    acc.clear()
    start = time.perf_counter()
    for _ in range(steps):
        td = env.rand_action(td)
        _, td = env.step_and_maybe_reset(td)
    wall = time.perf_counter() - start
    parts = dict(acc)
    parts["torchrl + policy"] = wall - sum(acc.values())
    return {"B": b, "steps/s": b * steps / wall, "split": {k: v / wall for k, v in parts.items()}}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, nargs="*", default=[1, 16, 64, 256])
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    print(f"full grid stack (ours), random policy, {args.threads} torch thread(s), one process")
    for b in args.batch:
        r = bench(b, max(50, args.steps * 64 // max(b, 64) if b > 64 else args.steps))
        split = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["split"].items())
        print(f"  B={b:4d}: {r['steps/s']:10,.0f} env steps/s   [{split}]")


if __name__ == "__main__":
    main()
