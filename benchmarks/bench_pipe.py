"""Throughput of the pipe-inspection env (PipeLTLEnv) under a uniformly random policy over the 5 actions.

Reports, each measured for ``--seconds`` of wall time after a warm-up:
  start-up     seconds to the first image: ManiSkill import + scene + IK + first render (shader compilation)
  per frame    the scene alone: move (set_qpos) and hand-camera render, robot links hidden (what the env does)
               and drawn (for comparison), in ms
  live         env steps/s of ``step_and_maybe_reset`` with render="live": every stepped env is rendered;
               num_workers=0 (one scene in this process renders the B envs in turn) and num_workers=N
               (the B renders of a step split over N spawned processes; at the largest --batch)
  cache        env steps/s with render="cache" (48 images rendered once, then looked up), and its build time
  stack        frames/s of the full LAQBL stack (make_pipe_env "ours": detector, query turns, belief) on top

The machine's load matters (lavapipe renders on the CPU): run it on an idle machine for figures to compare.

Usage: .venv/bin/python benchmarks/bench_pipe.py [--batch 1 8] [--workers 2] [--seconds 3]
"""

from __future__ import annotations

import argparse
import os
import time

import torch


def _timed(fn, seconds: float) -> tuple[int, float]:
    fn()  # warm-up
    steps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        steps += fn()
    return steps, elapsed


def _env_steps_per_s(env, seconds: float) -> float:
    state = {"td": env.reset()}
    b = env.batch_size[0]

    def step() -> int:
        cur = state["td"]
        cur.update(env.full_action_spec.rand())  # every action key (action, and query on the stack)
        _, state["td"] = env.step_and_maybe_reset(cur)
        return b

    steps, elapsed = _timed(step, seconds)
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--workers", type=int, nargs="+", default=[2], help="num_workers values for live rendering")
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement")
    parser.add_argument("--cache-batch", type=int, nargs="+", default=[16, 64])
    args = parser.parse_args()
    torch.set_num_threads(1)

    from laqbl_rl.envs import make_pipe_env, pipe, pipe_render, vulkan

    print(f"pipe env, random policy, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}, torch 1 thread")
    t0 = time.perf_counter()
    pipe.check_vulkan()
    scene = pipe_render._shared_scene({})
    print(f"start-up (import, scene, IK, first render): {time.perf_counter() - t0:.1f} s; IK error "
          f"{scene.ik_error_m * 1000:.3f} mm; Vulkan: {vulkan.vulkaninfo_summary() or '?'}")

    # -- the scene alone -----------------------------------------------------------------------------------
    cells = [(r, c) for r in range(pipe.GRID_ROWS) for c in range(pipe.GRID_COLS)]
    k = {"i": 0}

    def move() -> int:
        scene.move_to_cell(*cells[k["i"] % 24])
        k["i"] += 1
        return 1

    def frame(hide: bool):
        def f() -> int:
            move()
            scene.render_hand_camera(hide_robot=hide)
            return 1
        return f

    n, s = _timed(move, min(args.seconds, 1.0))
    print(f"per frame: move (set_qpos) {1000 * s / n:.3f} ms", end="")
    for hide, name in ((True, "render, robot hidden"), (False, "render, robot drawn")):
        n, s = _timed(frame(hide), args.seconds)
        print(f"; move + {name} {1000 * s / n:.2f} ms", end="")
    print()

    # -- live ----------------------------------------------------------------------------------------------
    print(f"{'mode':<26} {'B':>4} {'env steps/s':>12} {'ms/step':>9}")
    for b in args.batch:
        env = pipe.PipeLTLEnv(num_envs=b, render="live")
        r = _env_steps_per_s(env, args.seconds)
        print(f"{'live, in-process':<26} {b:>4} {r:>12,.0f} {1000 * b / r:>9.2f}")
    b = max(args.batch)
    for w in args.workers:  # one pool per worker count (each start-up costs a scene per worker)
        t0 = time.perf_counter()
        env = pipe.PipeLTLEnv(num_envs=b, render="live", num_workers=w)
        start = time.perf_counter() - t0
        r = _env_steps_per_s(env, args.seconds)
        env.close()
        print(f"{f'live, {w} workers':<26} {b:>4} {r:>12,.0f} {1000 * b / r:>9.2f}   (started in {start:.1f} s)")

    # -- cache ---------------------------------------------------------------------------------------------
    pipe_render._CELL_TABLES.clear()
    t0 = time.perf_counter()
    pipe.render_cell_table()
    print(f"cache: 48 images rendered in {time.perf_counter() - t0:.2f} s (scene already up)")
    for b in args.cache_batch:
        env = pipe.PipeLTLEnv(num_envs=b, render="cache")
        r = _env_steps_per_s(env, args.seconds)
        print(f"{'cache':<26} {b:>4} {r:>12,.0f} {1000 * b / r:>9.3f}")

    # -- full stack ----------------------------------------------------------------------------------------
    for render, b in (("live", max(args.batch)), ("cache", max(args.cache_batch))):
        env = make_pipe_env(b, "ours", seed=0, render=render)
        r = _env_steps_per_s(env, args.seconds)
        print(f"{f'stack ours, {render}':<26} {b:>4} {r:>12,.0f} {1000 * b / r:>9.2f}")


if __name__ == "__main__":
    main()
