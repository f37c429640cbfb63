# @package _global_
# Ladder, rung 2: 8 fixed tasks of the paper's space (drawn once, ltl.samplers.TaskSubsetSampler), one
# map, p_expert 0.5, no query failure.
env:
  task_sampler: grid_subset_8
  p_expert: 0.5
  query_failure_prob: 0.0
logger:
  exp_name: ladder2_${method}_seed${seed}
