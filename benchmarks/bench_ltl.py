"""LTL core throughput (issue: foundation): progression cold and memoised, and belief updates, on the
paper's grid tasks with episode-like traces. Prints progressions/s and belief updates/s."""

from __future__ import annotations

import random
import time

from laqbl_rl.belief import EMPTY, EpisodeBelief
from laqbl_rl.ltl import progress
from laqbl_rl.ltl import progression as prog_module
from laqbl_rl.ltl.samplers import GridTaskSampler

PROPS = tuple("abcdefghijkl")


def episode_traces(rng: random.Random, n_tasks: int, length: int = 100):
    """(task, trace): a trace visits random cells; 2/3 of the steps are null (moves without a query)."""
    sampler = GridTaskSampler()
    out = []
    for _ in range(n_tasks):
        task = sampler(rng)
        trace = [frozenset((rng.choice(PROPS),)) if rng.random() < 1 / 3 else EMPTY for _ in range(length)]
        out.append((task, trace))
    return out


def bench_progression(data) -> tuple[float, float]:
    prog_module.clear_caches()
    n = 0
    t = time.perf_counter()
    for task, trace in data:
        f = task.formula
        for sigma in trace:
            f = progress(f, sigma)
            n += 1
    cold = n / (time.perf_counter() - t)
    n = 0
    t = time.perf_counter()
    for task, trace in data:  # the same progressions again: dict lookups
        f = task.formula
        for sigma in trace:
            f = progress(f, sigma)
            n += 1
    warm = n / (time.perf_counter() - t)
    return cold, warm


def bench_belief(data, rng: random.Random) -> float:
    """Eq. 2 updates with detector outputs like the grid's (ab cell: a/b 0.95-0.05 or 0.5-0.5)."""
    n = 0
    t = time.perf_counter()
    for task, trace in data:
        ep = EpisodeBelief(task)
        for sigma in trace:
            if sigma and next(iter(sigma)) in ("a", "b"):
                p = rng.choice((0.95, 0.5))
                ev = [(frozenset("a"), p), (frozenset("b"), 1 - p)]
            else:
                ev = [(sigma, 1.0)]
            out = ep.step(ev, sigma)
            n += 1
            if out.terminated:
                break
    return n / (time.perf_counter() - t)


def main() -> None:
    rng = random.Random(0)
    data = episode_traces(rng, 2000)
    cold, warm = bench_progression(data)
    prog_module.clear_caches()
    belief_cold = bench_belief(data, random.Random(1))
    belief_warm = bench_belief(data, random.Random(1))
    print("LTL core (2000 grid tasks x 100-step traces, 1/3 of steps with an event)")
    print(f"  progression, cold cache : {cold:12,.0f} progressions/s")
    print(f"  progression, memoised   : {warm:12,.0f} progressions/s")
    print(f"  belief update, cold     : {belief_cold:12,.0f} updates/s")
    print(f"  belief update, memoised : {belief_warm:12,.0f} updates/s")


if __name__ == "__main__":
    main()
