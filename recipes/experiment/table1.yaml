# @package _global_
# Paper Table I / Fig. 3(d): p_expert 0.5 and query failure 0.1 (a query on an empty cell ends the
# episode with probability 0.1).   make train-grid ARGS="+experiment=table1 seed=0"
env:
  p_expert: 0.5
  query_failure_prob: 0.1
logger:
  exp_name: table1_${method}_seed${seed}
loss:
  normalize_advantage: true  # README, "Training": why
