# @package _global_
# Paper Fig. 3(a): Expert drawn with probability 0.95, no query failure (Section V.B; the failure rule
# belongs to Fig. 3(d) / Table I).   make train-grid ARGS="+experiment=fig3a seed=1"
env:
  p_expert: 0.95
  query_failure_prob: 0.0
logger:
  exp_name: fig3a_${method}_seed${seed}
loss:
  normalize_advantage: true  # README, "Training": why
