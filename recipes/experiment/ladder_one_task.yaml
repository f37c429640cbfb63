# @package _global_
# Ladder, rung 1: the paper's Fig. 5 task F (a & F e) | F (b & F d) | F (l & F c) on one map (the
# seed's), p_expert 0.5, no query failure. The smallest setting in which the reactive choice can be learned.
env:
  task_sampler: fig5
  p_expert: 0.5
  query_failure_prob: 0.0
logger:
  exp_name: ladder1_${method}_seed${seed}
