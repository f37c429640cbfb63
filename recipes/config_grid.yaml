# LAQBL on the 7x7 grid (paper Section V.B). Override anything from the command line:
#   make train-grid ARGS="seed=3 method=ltl2action collector.total_frames=2000000"
# Keys not listed here are rejected (Hydra struct mode, then laqbl_rl.training.config.from_dict).
seed: 0
method: ours            # ours | ltl2action | regular_query | query_action
threads: 1              # torch intra-op threads
device: cpu             # where the PPO update runs: cpu | cuda | cuda:N (envs, belief and collector stay on the CPU)
resume: false           # continue from <logger.log_dir>/<run name>/checkpoint.pt
init_from: ""           # warm start from another run's checkpoint.pt (same method/env/model; README, "Training")
branch_from: ""         # continue another run's checkpoint.pt in full under this config (README, "Training")

env:
  name: grid
  num_envs: 16          # envs in the collector's batched env (LTL2Action: 16 processes)
  max_steps: 200        # episode length; move and query steps both count (paper)
  depth: "2-4"          # task depth (paper: 2-4 for training)
  task_sampler: grid     # grid (paper) | fig5 | grid_subset_<n> | section_va | Until_a_b_c_d (ltl.samplers)
  detector: expert_beginner
  detector_checkpoint: ""  # detector=cnn only, which is the pipe's (recipes/config_pipe.yaml)
  p_expert: 0.5         # paper Fig. 3(b) / Table I
  p_high: 0.95
  p_low: 0.5
  query_failure_prob: 0.1
  bonus: 0.4            # r~
  bonus_start: null     # bonus schedule (beyond the paper): r~ from this to env.bonus over
  bonus_anneal_frames: 0 # this many training frames (null/0: env.bonus throughout, the paper)
  bonus_gate: null      # the schedule's clock runs only while P(wrong | through), Expert, pooled over
  bonus_gate_window: 50 # this many updates, is <= bonus_gate (needs async_collection=false; README "The bonus schedule")
  map_seed: null        # the fixed training map's seed (null: the run's seed); several seeds on one map
  max_support: 8        # K
  max_nodes: 64         # N
  new_map_each_episode: false
  random_start: false  # grid: exploring starts (a random empty start cell), beyond the paper
  near_uncertain_start: 0.0  # grid: P(an episode starts beside an ab cell), a training aid beyond the paper
  agent_centric: false  # grid: the map rolled so the agent is the centre pixel (LTL2Action's Letter-7x7-v3 view)
  light_query_veto: 0.0  # beyond the paper, a diagnostic: void certain readings that complete only a branch below this belief (0: off)

collector:
  frames_per_batch: 2048  # 16 envs x 128 steps
  total_frames: 20000000  # LTL2Action's letter-grid budget
  async_collection: true  # collect in a worker process while the update runs (both cores; <= 1 update of lag)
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
  guided_stop_frames: 0  # from this many frames on, neither guide starts a walk (0: guide throughout)
  task_priority_temperature: null  # beyond the paper: draw a task subset's tasks by how little their choice follows
  task_priority_uniform: 0.2  # the reading (T, small: concentrated; null: uniform), rho of them uniformly, the
  task_priority_window: 50  # counts decayed over this many updates, from this frame count on (needs
  task_priority_start: 0  # async_collection=false and env.task_sampler=grid_subset_<n>): README "Task priority";
  task_priority_prior_episodes: 5.0  # a task measured on few episodes has its gap shrunk towards 0 by this many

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
