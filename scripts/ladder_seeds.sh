#!/usr/bin/env bash
# A rung of the ladder over seeds with one lever (README, "Ladder, rung 1, over seeds and maps"): train each seed (its map),
# then evaluate 1000 episodes (test seed 10000, centre start, the final r~).
#   taskset -c 1 scripts/ladder_seeds.sh TAG "override ..." SEED...
#   e.g. scripts/ladder_seeds.sh norm "loss.normalize_advantage=true" 0 1 2   -> runs/ladder_norm/ladder1_ours_seed*
# Environment: RUNG=1 (the Fig. 5 task, +experiment=ladder_one_task) | 2 (8 tasks, ladder_few_tasks) |
# 3 (the whole space, ladder_full); FRAMES (default 300000; an override collector.total_frames=... wins);
# METHOD (default ours).
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
rung=${RUNG:-1}; frames=${FRAMES:-300000}; method=${METHOD:-ours}
case $rung in
  1) experiment=ladder_one_task ;;
  2) experiment=ladder_few_tasks ;;
  3) experiment=ladder_full ;;
  *) echo "RUNG must be 1, 2 or 3, got $rung" >&2; exit 2 ;;
esac
tag=$1; over=$2; shift 2
for s in "$@"; do
  # shellcheck disable=SC2086  # the overrides are words
  .venv/bin/python recipes/train_grid.py +experiment="$experiment" method="$method" seed="$s" \
     collector.total_frames="$frames" collector.async_collection=false logger.progress_bar=false \
     logger.log_dir="runs/ladder_$tag" resume=true $over
  run="runs/ladder_$tag/ladder${rung}_${method}_seed$s"
  .venv/bin/python -m laqbl_rl.evaluate --checkpoint "$run/checkpoint.pt" --episodes 1000 --seed 10000 --json \
     > "$run.eval.json.tmp" && mv "$run.eval.json.tmp" "$run.eval.json"
done
