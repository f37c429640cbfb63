# LAQBL on the piping-inspection task (paper Section VI.C, "Piping Inspection by Robot Arm"): a Panda's hand
# camera (80x60 RGB) over a 6x4 grid of viewpoints in front of a pipe panel (ManiSkill3/SAPIEN;
# laqbl_rl.envs.pipe). Same groups and keys as config_grid.yaml, plus env.render / env.num_workers.
# Override anything from the command line:
#   make train-pipe ARGS="seed=3 method=ltl2action collector.total_frames=2000000"
# Needs the [pipe] extra and a Vulkan driver: `make train-pipe` installs both (make setup-pipe).
# Keys not listed here are rejected (Hydra struct mode, then laqbl_rl.training.config.from_dict).
seed: 0
method: ours            # ours | ltl2action | regular_query | query_action
threads: 1              # torch intra-op threads
device: cpu             # where the PPO update runs: cpu | cuda | cuda:N (envs, belief and collector stay on the CPU)
resume: false           # continue from <logger.log_dir>/<run name>/checkpoint.pt
init_from: ""           # warm start from another run's checkpoint.pt (same method/env/model; README, "Training")
branch_from: ""         # continue another run's checkpoint.pt in full under this config (README, "Training")

env:
  name: pipe
  num_envs: 16          # envs in the collector's batched env (LTL2Action: 16 processes)
  max_steps: 200        # episode length; move and query steps both count (paper)
  depth: "2-4"          # task depth (paper: the navigation task's space, with normal/abnormal as a/b)
  task_sampler: grid     # grid: the pipe's own task space (normal/abnormal as a/b); or a sampler id
  detector: expert_beginner  # expert_beginner | accuracy | perfect | cnn (with env.detector_checkpoint)
  detector_checkpoint: ""  # env.detector=cnn: the learned detector (docs/checkpoints/cnn_detector.pt)
  p_expert: 0.5         # paper Fig. 3(b) / Table I
  p_high: 0.95
  p_low: 0.5
  query_failure_prob: 0.1
  bonus: 0.4            # r~
  bonus_start: null     # bonus schedule (beyond the paper): r~ from this to env.bonus over
  bonus_anneal_frames: 0 # this many training frames (null/0: env.bonus throughout, the paper)
  bonus_gate: null      # the schedule's clock runs only while P(wrong | through), Expert, pooled over
  bonus_gate_window: 50 # this many updates, is <= bonus_gate (needs async_collection=false; README "The bonus schedule")
  map_seed: null        # grid only (the pipe's layout is fixed)
  max_support: 8        # K
  max_nodes: 64         # N
  new_map_each_episode: false   # the pipe layout is fixed (true is rejected)
  random_start: false  # grid only
  near_uncertain_start: 0.0  # grid only
  agent_centric: false  # grid only
  light_query_veto: 0.0  # beyond the paper, a diagnostic (docs/reactivity_log.md, "The loss is in one query"); 0: off
  render: live          # live: render the scene at every step (the arm moves to the cell); cache: the 24 cells
                        # x 2 gauge readings rendered once, then looked up -- exact, the scene is static
                        # (tests check cached == live), and about 50x faster on this CPU
  num_workers: 2        # render processes for render=live (the CPU backend runs one ManiSkill env per process)

collector:
  frames_per_batch: 2048  # 16 envs x 128 steps
  total_frames: 20000000  # the grid's budget (the paper gives none for the pipe task)
  async_collection: false  # the pipe collects in this process (its render workers, env.num_workers, need it)
  guided_switch_prob: 0.0  # beyond the paper: the share of Beginner-read episodes whose first moves after the reading a script makes
  guided_switch_max_moves: 6  # (left out of the action loss; needs async_collection=false): README "Guided switches"
  guided_switch_mode: prefix  # prefix: the first 1..max_moves moves | backward: all but the path's last l,
  guided_switch_leave_moves: 16  # l uniform in 0..L, L from 0 to this over
  guided_switch_leave_frames: 300000  # this many frames (the chain learned from its end)
  guided_switch_route: direct  # direct: rows, then columns | clear: round other events' cells (the agent queries)
  guided_switch_after: beginner  # which ab readings start a guided switch: beginner | any (an Expert's too)
  guided_switch_leave_from: event  # backward l counts moves to: event (the next one) | goal (the disjunct's end)
  guided_approach_prob: 0.0  # the share of episodes whose walk to the ab cell a script makes, but its last l
  guided_approach_leave_moves: 8  # moves, l uniform in 0..L_a, L_a from 0 to this over
  guided_approach_leave_frames: 300000  # this many frames: README "Guided switches"

loss:
  gamma: 0.99            # per own decision of each actor (discount); LTL2Action 0.94 (README, "The objective check")
  discount: per_decision  # per_decision | per_step (training/advantage.py)
  lmbda: 0.95
  clip_epsilon: 0.2
  clip_value: true
  entropy_coeff: 0.01
  critic_coeff: 0.5
  normalize_advantage: false
  epochs: 4
  minibatch_size: 256
  query_normalize_advantage: null  # the query policy's own (null: as the action policy's; beyond the paper)
  query_entropy_coeff: null
  policy_loss: clip  # clip (the paper's) | kl (adaptive KL penalty, beyond the paper)
  kl_target: 0.01
  kl_beta: 1.0
  uncertainty_weight: 0.0  # weight decisions by 1 + c H(belief) (beyond the paper; 0: unweighted)
  guide_imitation_coeff: 0.0  # imitate guided moves with a positive advantage (beyond the paper; needs the guides)

optim:
  name: adam  # adam (the paper's) | sgd (beyond the paper; with momentum)
  lr: 0.0003
  momentum: 0.0  # sgd only
  eps: 1.0e-8
  max_grad_norm: 0.5
  query_lr: null  # the query policy's own lr (null: lr; 0 holds it fixed; beyond the paper)
  uncertain_head_lr: null  # lr of model.uncertain_head's second heads (null: the actor's lr; beyond the paper)
  lr_schedule: constant  # constant (the paper's) | linear | cosine: every lr times g(frames) (beyond the paper)
  lr_anneal_start: 0  # frames before the lr starts to fall
  lr_anneal_frames: null  # frames over which it falls (required for linear / cosine)
  lr_final_factor: 0.1  # g from lr_anneal_start + lr_anneal_frames on: README "A learning rate that falls"

model:
  belief_confidence: false  # append max_psi b(psi) to the policies' features (beyond the paper)
  top_branch_feature: false  # append the heaviest branch's own embedding f(x_top) next to e_b (beyond the paper)
  support_feature: false  # append f(mean of the support's root features): every branch at one weight (beyond the paper)
  uncertain_head: null  # a second actor head for decisions whose largest belief weight is below this (beyond the paper; needs belief_confidence)
  privileged_critic: false  # the critics also read the hidden truth psi_truth (asymmetric actor-critic; beyond the paper)

logger:
  backend: csv          # csv | tensorboard | none
  log_dir: runs
  exp_name: ""          # default: <env>_<method>_seed<seed>
  log_interval: 1
  checkpoint_interval: 10
  progress_bar: true
  overwrite: false      # true: start over in a folder that holds a run (the old one is moved
                        # aside to <run name>.old-<time>); without it that needs resume=true

hydra:
  run:
    dir: ${logger.log_dir}/hydra/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null
  job:
    chdir: false
