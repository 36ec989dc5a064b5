# @package _global_
# Departure from the paper for quick results: the same 16,384 samples per update, but 256 envs
# x 64 steps and 2,048-sample minibatches (8 per epoch instead of 256), lr 1e-3. One RARL run.
defaults:
  - override /recipe: single
train:
  n_envs: 256
ppo:
  n_steps: 64
  minibatch_size: 2048
  n_epochs: 10
  lr: 1.0e-3
