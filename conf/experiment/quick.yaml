# @package _global_
# The quick recipe (docs/learning.md; benchmarks/learning_check.py's default): the default
# recipe under stochastic uncertainty (in wall time the aircraft learns fastest there), 256 envs
# x 64 steps (the same 16,384 samples per update as Table III), 2,048-sample minibatches and
# lr 1e-3; the aircraft also observes filtered airspeed / cross-track / height errors, error
# channels are softsign-squashed instead of clipped, an early end costs 50, each run delivers
# its iterate with the best score on 200 validation trials (every 10 iterations), and two such
# runs (seeds seed and seed + 1000, one process and core each) are trained side by side and
# delivered as their ensemble (the mean action; docs/learning.md, section 4).
defaults:
  - override /train: stochastic
  - override /recipe: single   # one run, also with train=rarl on the command line
train:
  n_iter: 250
  n_envs: 256
  eval_every: 10
  eval_trials: 200
  select_best: true
  population: 2
  population_policy: ensemble
ppo:
  n_steps: 64
  minibatch_size: 2048
  n_epochs: 10
  lr: 1.0e-3
env:
  integral_channels: [V_r, cross, down]
  integral_scale: [2.0, 2.0, 2.0]
  obs_squash: softsign
  reward:
    termination_penalty: 50.0
