# @package _global_
# Paper Fig. 3(b)/(c): Expert or Beginner with probability 0.5 each, no query failure.
#   make train-grid ARGS="+experiment=fig3b method=ltl2action seed=2"
env:
  p_expert: 0.5
  query_failure_prob: 0.0
logger:
  exp_name: fig3b_${method}_seed${seed}
loss:
  normalize_advantage: true  # README, "Training": why
