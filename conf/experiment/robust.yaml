# @package _global_
# Stage 2 of the robust recipe (docs/learning.md, section 5, "The penalty recipe at 500 and
# 1000 RARL iterations"; results/runs/kpath05_hold_corners_airspeed500_s<S>): RARL-500 at the
# quick shape from a stage-1 run (experiment=robust_start), which the user names with
# train.init_from=<run dir>. The adversary plays in half of the envs; in the other half every
# episode holds a Delta_C corner for the whole flight; the reward adds an airspeed term and a
# linear path-error penalty of 0.05 per m; lr 3e-4; the delivered policy is the last iterate
# (the one measured). Fly it with evaluate.py's protection=env integrator=env overrides
# (README, "Learning to fly").
defaults:
  - robust_start
  - override /train: rarl
  - _self_
train:
  n_iter: 500
  adversary_share: 0.5
  select_best: false
ppo:
  lr: 3.0e-4
env:
  stochastic_dwell: 1.0
  dwell_time: 60.0
  reward:
    k1_airspeed: 0.2
    k_path: 0.05
