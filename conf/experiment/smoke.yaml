# @package _global_
# A tiny run (about a minute on a 2-core laptop): checks the whole pipeline, learns nothing.
# One RARL run (recipe=single; tests/training/test_train_e2e.py trains tiny staged runs).
defaults:
  - override /recipe: single
train:
  n_iter: 2
  n_envs: 4
  compile_env: false
  compile_update: false
  compile_policy: false
  eval_trials: 4          # the learning-curve point at the end flies 4 short-lived trials
ppo:
  n_steps: 64
  minibatch_size: 64
  n_epochs: 2
logging:
  tensorboard: true
