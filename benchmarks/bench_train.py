"""End-to-end training throughput of ``ours`` at the default config (collection + PPO update), with the
split between the PPO update, everything outside it (collection, advantages), and the R-GCN's forward
passes (wherever they run; its backward is part of the update).

Usage: .venv/bin/python benchmarks/bench_train.py [--frames 10240] [--method ours]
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
    update = trainer_module._update

    def timed_update(*a, **k):
        t = time.perf_counter()
        try:
            return update(*a, **k)
        finally:
            acc["update"] += time.perf_counter() - t

    trainer_module._update = timed_update
    log_dir = tempfile.mkdtemp()
    cfg = from_dict({"method": args.method, "collector": {"total_frames": args.frames},
                     "logger": {"log_dir": log_dir, "backend": "none", "progress_bar": False}})
    t = time.perf_counter()
    trainer_module.train(cfg)
    wall = time.perf_counter() - t
    shutil.rmtree(log_dir, ignore_errors=True)
    print(f"end-to-end training, method={args.method}, {args.frames} frames, default config, "
          f"{torch.get_num_threads()} torch thread(s)")
    print(f"  {args.frames / wall:,.0f} frames/s  (wall {wall:.1f} s, incl. start-up)")
    print(f"  PPO update (advantages excluded): {100 * acc['update'] / wall:.0f}% of wall")
    print(f"  R-GCN forward passes (collection + update; backward not included): {100 * acc['gnn'] / wall:.0f}%")
    print(f"  collection + advantages + logging (outside the PPO update): {100 * (wall - acc['update']) / wall:.0f}%")


if __name__ == "__main__":
    main()
