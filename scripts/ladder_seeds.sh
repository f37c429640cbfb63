#!/usr/bin/env bash
# A rung of the ladder over seeds with one lever (README, "Ladder, rung 1, over seeds and maps"): train each seed (its map),
# then evaluate 1000 episodes (test seed 10000, centre start, the final r~).
#   taskset -c 1 scripts/ladder_seeds.sh TAG "override ..." SEED...
#   e.g. scripts/ladder_seeds.sh norm "loss.normalize_advantage=true" 0 1 2   -> runs/ladder_norm/ladder1_ours_seed*
# Environment: RUNG=1 (the Fig. 5 task, +experiment=ladder_one_task) | 2 (8 tasks, ladder_few_tasks) |
# 3 (the whole space, ladder_full); FRAMES (default 300000; an override collector.total_frames=... wins);
# STAGES="F1 F2 ..." (instead of FRAMES: train each seed in resumed stages to F1, then F2, ..., evaluating after
# each and keeping that evaluation as runs/ladder_TAG/ladderR_METHOD_seedS_{F/1000}k.eval.json; a stage the run
# has already reached resumes, trains nothing and is evaluated again; each stage's checkpoint is kept too, as
# ..._{F/1000}k.pt, for a later run to branch from); METHOD (default ours).
# "{seed}" in the overrides is replaced by each seed, e.g. a paired test of one lever from another rung's stage:
#   STAGES="2000000" scripts/ladder_seeds.sh stop1m "collector.guided_stop_frames=1000000
#     branch_from=runs/ladder_base/ladder2_ours_seed{seed}_1000k.pt <the base run's overrides>" 3 4
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
rung=${RUNG:-1}; method=${METHOD:-ours}
case $rung in
  1) experiment=ladder_one_task ;;
  2) experiment=ladder_few_tasks ;;
  3) experiment=ladder_full ;;
  *) echo "RUNG must be 1, 2 or 3, got $rung" >&2; exit 2 ;;
esac
if [[ -n ${STAGES:-} && -n ${FRAMES:-} ]]; then
  echo "set FRAMES (one stage) or STAGES (several, e.g. STAGES=\"1000000 2000000\"), not both" >&2; exit 2
fi
stages=${STAGES:-${FRAMES:-300000}}
last=0
for f in $stages; do
  if ! [[ $f =~ ^[1-9][0-9]*$ ]] || (( f <= last )); then
    echo "STAGES must be increasing positive frame counts (e.g. STAGES=\"1000000 2000000\"), got \"$stages\"" >&2; exit 2
  fi
  last=$f
done
if (( $# < 3 )); then
  echo "usage: scripts/ladder_seeds.sh TAG \"override ...\" SEED... (at least one seed; \"\" for no overrides)" >&2; exit 2
fi
tag=$1; over=$2; shift 2
for s in "$@"; do
  run="runs/ladder_$tag/ladder${rung}_${method}_seed$s"
  seed_over=${over//\{seed\}/$s}
  for f in $stages; do
    # shellcheck disable=SC2086  # the overrides are words
    .venv/bin/python recipes/train_grid.py +experiment="$experiment" method="$method" seed="$s" \
       collector.total_frames="$f" collector.async_collection=false logger.progress_bar=false \
       logger.log_dir="runs/ladder_$tag" resume=true $seed_over
    .venv/bin/python -m laqbl_rl.evaluate --checkpoint "$run/checkpoint.pt" --episodes 1000 --seed 10000 --json \
       > "$run.eval.json.tmp" && mv "$run.eval.json.tmp" "$run.eval.json"
    if [[ -n ${STAGES:-} ]]; then
      stage="${run}_$((f / 1000))k"; kept="$stage.eval.json"
      cp "$run.eval.json" "$kept.tmp" && mv "$kept.tmp" "$kept"
      cp "$run/checkpoint.pt" "$stage.pt.tmp" && mv "$stage.pt.tmp" "$stage.pt"
      echo "$(date -u +%FT%TZ) $tag seed $s stage $f evaluated: $kept"
    fi
  done
done
