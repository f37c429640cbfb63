"""Throughput of the base grid env (GridLTLEnv) under a uniformly random policy over the 5 actions.

Env steps per second (B envs x iterations / wall time), for three ways of driving the env:
  _step         the env's own `_step` alone (no TorchRL bookkeeping, no resets)
  step_reset    `env.step_and_maybe_reset` with `action_spec.rand()` (what a collector does per step;
                includes the auto-resets every `max_steps`)
  rollout       `env.rollout(T, break_when_any_done=False)` (adds per-step copies and the final stack)

Usage: .venv/bin/python benchmarks/bench_grid_env.py [--batch 1 16 64 256] [--seconds 1.0] [--new-map]
"""

from __future__ import annotations

import argparse
import time

import torch

from laqbl_rl.envs import GridLTLEnv
from laqbl_rl.keys import ACTION


def _timed(fn, seconds: float) -> tuple[int, float]:
    """Calls fn() (one iteration, returns the env steps it made) until `seconds` have passed."""
    fn()  # warm-up
    steps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        steps += fn()
    return steps, elapsed


def bench(num_envs: int, seconds: float, new_map: bool) -> dict[str, float]:
    env = GridLTLEnv(num_envs=num_envs, seed=0, new_map_each_episode=new_map)
    results = {}

    td = env.reset()
    gen = torch.Generator().manual_seed(0)

    def raw() -> int:
        td.set(ACTION, torch.randint(0, 5, (num_envs,), generator=gen))
        env._step(td)
        return num_envs

    results["_step"] = _timed(raw, seconds)

    state = {"td": env.reset()}

    def step_reset() -> int:
        cur = state["td"]
        cur.set(ACTION, env.action_spec.rand())
        _, state["td"] = env.step_and_maybe_reset(cur)
        return num_envs

    results["step_reset"] = _timed(step_reset, seconds)

    horizon = 256

    def rollout() -> int:
        env.rollout(horizon, break_when_any_done=False)
        return num_envs * horizon

    results["rollout"] = _timed(rollout, seconds)
    return {k: steps / elapsed for k, (steps, elapsed) in results.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 16, 64, 256])
    parser.add_argument("--seconds", type=float, default=1.0, help="wall time per measurement")
    parser.add_argument("--new-map", action="store_true", help="new_map_each_episode=True")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"GridLTLEnv, random policy, torch {torch.__version__}, 1 thread, new_map={args.new_map}")
    print(f"{'B':>5} {'_step':>14} {'step_reset':>14} {'rollout':>14}   (env steps/s)")
    for num_envs in args.batch:
        r = bench(num_envs, args.seconds, args.new_map)
        print(f"{num_envs:>5} {r['_step']:>14,.0f} {r['step_reset']:>14,.0f} {r['rollout']:>14,.0f}")


if __name__ == "__main__":
    main()
