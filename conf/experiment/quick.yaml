# @package _global_
# The quick recipe (docs/learning.md; benchmarks/learning_check.py's default): the default
# recipe under stochastic uncertainty (in wall time the aircraft learns fastest there, see
# docs/learning.md), 256 envs x 64 steps (the same 16,384 samples per update as Table III),
# 2,048-sample minibatches (8 per epoch instead of 256) and lr 1e-3; about 10 min here.
defaults:
  - override /train: stochastic
train:
  n_iter: 1000
  n_envs: 256
  eval_every: 100
ppo:
  n_steps: 64
  minibatch_size: 2048
  n_epochs: 10
  lr: 1.0e-3
