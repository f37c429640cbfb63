"""End-to-end training throughput of ``ours`` at the default config (collection + PPO update), with the
split between the PPO update, everything outside it (collection, advantages), and the R-GCN's forward
passes (wherever they run; its backward is part of the update).

Usage: .venv/bin/python benchmarks/bench_train.py [--frames 10240] [--method ours] [--sync] [--num-envs 64]
       [--device cuda]   (the update on a GPU, the envs and the collector on the CPU: the ``device`` key)
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time

import torch

from laqbl_rl.models.encoders import RGCNRootEncoder
from laqbl_rl.training import from_dict
from laqbl_rl.training import trainer as trainer_module


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=10240)
    p.add_argument("--method", default="ours")
    p.add_argument("--sync", action="store_true", help="collector.async_collection=false (collect, then update)")
    p.add_argument("--num-envs", type=int, default=None, help="env.num_envs (frames_per_batch stays 2048)")
    p.add_argument("--device", default="cpu", help="the device key: where the PPO update runs (cpu, cuda, cuda:N)")
    args = p.parse_args()
    acc = {"gnn": 0.0, "update": 0.0}

    gnn_forward = RGCNRootEncoder.forward

    def timed_gnn(self, graphs):  # forward passes only (collection, advantages, PPO minibatches)
        t = time.perf_counter()
        try:
            return gnn_forward(self, graphs)
        finally:
            acc["gnn"] += time.perf_counter() - t

    RGCNRootEncoder.forward = timed_gnn
    update = trainer_module.ppo_step

    def timed_update(*a, **k):
        t = time.perf_counter()
        try:
            return update(*a, **k)
        finally:
            acc["update"] += time.perf_counter() - t

    trainer_module.ppo_step = timed_update
    log_dir = tempfile.mkdtemp()
    overrides = {"method": args.method, "collector": {"total_frames": args.frames, "async_collection": not args.sync},
                 "logger": {"log_dir": log_dir, "backend": "none", "progress_bar": False}, "device": args.device}
    if args.num_envs:
        overrides["env"] = {"num_envs": args.num_envs}
    cfg = from_dict(overrides)
    t = time.perf_counter()
    trainer_module.train(cfg)
    wall = time.perf_counter() - t
    shutil.rmtree(log_dir, ignore_errors=True)
    mode = "sync (collect, then update; one process)" if args.sync else "async (collector in a worker process)"
    where = "cpu" if args.device == "cpu" else f"{args.device} ({torch.cuda.get_device_name(args.device)})"
    print(f"end-to-end training, method={args.method}, {args.frames} frames, {cfg.env.num_envs} envs, {mode}, "
          f"{torch.get_num_threads()} torch thread(s) in this process, update on {where}")
    print(f"  {args.frames / wall:,.0f} frames/s  (wall {wall:.1f} s, incl. start-up)")
    print(f"  PPO update (advantages included): {100 * acc['update'] / wall:.0f}% of wall")
    print(f"  R-GCN forward passes in this process (backward not included): {100 * acc['gnn'] / wall:.0f}%")
    print(f"  outside the PPO update (waiting for / running collection, logging): "
          f"{100 * (wall - acc['update']) / wall:.0f}%")


if __name__ == "__main__":
    main()
