#!/usr/bin/env bash
# Evaluate trained runs as in the paper's Table I: p_expert 0.5, query failure 0.1, 1000 episodes on the
# training map with test seeds, depth 2-4 (training distribution) and 5 (out of distribution).
# Usage: scripts/evaluate_runs.sh runs/<run> [runs/<run> ...] > results.jsonl
set -euo pipefail
PY=${PY:-.venv/bin/python}
for run in "$@"; do
  for depth in 2-4 5; do
    $PY -m laqbl_rl.evaluate --checkpoint "$run/checkpoint.pt" --episodes "${EPISODES:-1000}" --num-envs 50 \
      --seed 10000 --depth "$depth" --p-expert 0.5 --query-failure-prob 0.1 --json
  done
done
