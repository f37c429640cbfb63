# @package _global_
# Ladder, rung 3: the paper's whole task space (depth 2-4), one map, p_expert 0.5, no query failure
# (= fig3b).
env:
  task_sampler: grid
  p_expert: 0.5
  query_failure_prob: 0.0
logger:
  exp_name: ladder3_${method}_seed${seed}
