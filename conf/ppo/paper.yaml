# PPO hyperparameters, paper Table III (+ SB3 defaults the paper relied on): the recipe of
# ppo/base (cz150_marl.training.config.PPOConfig) with the paper's discount.
# `python train.py ppo=paper --cfg job` prints them all.
defaults:
  - base
  - _self_

gamma: 0.99             # discount factor (the recipe: 0.995)
