# The grid study (issue #11, README "Reproducing the paper"): `make reproduce-grid [ARGS="key=value ..."]`,
# e.g. ARGS="seeds=[0,1,2,3,4,5,6,7,8,9,10,11,12,13,14]" (the paper's 15) or ARGS="total_frames=2000000".
# Checked at the door by laqbl_rl.sweep.config (its docstring has every key).
#
# The defaults fit this 2-core machine in about 4 hours:
#   runs     = (3 + 3 + 4 methods) x 3 seeds                          = 30, 2 at a time -> 15 rounds
#   training = 655,360 frames (320 updates of 2048) at ~770 frames/s  ~ 850 s per run (1 core, 1 thread;
#              README "Benchmarks": 773 frames/s with --sync, the one-process loop a trial runs)
#   eval     = 2 depths x 2 detectors x 500 episodes, ~12 episodes/s  ~ 170 s per run
#   total    ~ 15 x (850 + 170) s                                    ~ 4.2 h
# (655,360 frames is the budget of the earlier single-seed evidence runs, docs/results/table1_*_seed0.jsonl;
# the paper trains much longer: expect its curves to be cut short here.)
settings: [fig3a, fig3b, table1]   # recipes/experiment/<name>.yaml
methods:                           # per setting: Fig. 3(a)(b)(c) compare the belief to its baselines,
  fig3a: [ours, ltl2action, regular_query]   # Table I and Fig. 3(d) the four architectures
  fig3b: [ours, ltl2action, regular_query]
  table1: [ours, ltl2action, regular_query, query_action]
seeds: [0, 1, 2]                   # paper: 15 seeds (0..14)
total_frames: 655360               # per run; or per setting: {fig3a: .., fig3b: .., table1: ..}
episodes: 500                      # evaluation episodes per fixed detector (Expert, Beginner) and depth
depths: ["2-4", "5"]               # evaluation task depths: training distribution, out of distribution
test_seed: 10000                   # evaluation episode seed (training seeds are the small integers above)
max_concurrent: 2                  # trials at once, 1 CPU and 1 torch thread each (with RAY_ADDRESS: the cluster's)
max_failures: 1                    # retries of a failed trial (a retry resumes its checkpoint)
log_dir: runs/grid_study           # run folders <log_dir>/<setting>_<method>_seed<s>, Ray's files in <log_dir>/ray
study_dir: docs/results/grid_study # runs/*.json and curves/*.csv (committed), read by scripts/report_grid.py
figures_dir: docs/figures/grid_study  # the report step's figures
train_config: config_grid          # recipes/config_grid.yaml, composed with +experiment=<setting>
overrides: []                      # Hydra overrides for every run, e.g. ["env.num_envs=8"]
progress_interval_s: 60            # seconds between progress lines when not on a terminal
report: true                       # end with `python scripts/report_grid.py --from-results <study_dir>`
