# @package _global_
# Paper Fig. 4 (Section V.A): the belief-embedding experiment. The six until tasks (ltl.samplers
# SECTION_VA_TASKS, sampler id fig4), the random-confidence detector (per-episode confidence uniform over
# 0.60..1.00, transforms.EventDetector kind "accuracy"), no query failure. The method is regular_query:
# Section V.A trains and studies the action policy alone ("the agent observes this probability as its
# uncertainty in the grid ab"), so the detector is read on every query step (no query policy to learn).
#   .venv/bin/python recipes/train_grid.py +experiment=fig4 collector.total_frames=1500000
#   .venv/bin/python scripts/fig4_belief_embedding.py --checkpoint runs/fig4/fig4_regular_query_seed0/checkpoint.pt
method: regular_query
env:
  task_sampler: fig4
  detector: accuracy
  query_failure_prob: 0.0
logger:
  exp_name: fig4_${method}_seed${seed}
loss:
  normalize_advantage: true  # README, "Training": why
