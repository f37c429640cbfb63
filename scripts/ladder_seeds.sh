#!/usr/bin/env bash
# Rung 1 of the ladder over seeds with one lever (README, "The ladder over seeds"): train the Fig. 5 task on
# one map for 300k frames per seed, then evaluate 1000 episodes (test seed 10000, centre start).
#   taskset -c 1 scripts/ladder_seeds.sh TAG "override ..." SEED...
#   e.g. scripts/ladder_seeds.sh norm "loss.normalize_advantage=true" 0 1 2   -> runs/ladder_norm/
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
tag=$1; over=$2; shift 2
for s in "$@"; do
  # shellcheck disable=SC2086  # the overrides are words
  .venv/bin/python recipes/train_grid.py +experiment=ladder_one_task seed="$s" collector.total_frames=300000 \
     collector.async_collection=false logger.progress_bar=false logger.log_dir="runs/ladder_$tag" resume=true $over
  .venv/bin/python -m laqbl_rl.evaluate --checkpoint "runs/ladder_$tag/ladder1_ours_seed$s/checkpoint.pt" \
     --episodes 1000 --seed 10000 --json > "runs/ladder_$tag/ladder1_ours_seed$s.eval.json"
done
