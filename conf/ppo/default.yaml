# PPO recipe of this project (docs/learning.md): Table III with gamma 0.995. The defaults are
# those of cz150_marl.training.config.PPOConfig, stored by cz150_marl.config_store as ppo/base;
# `python train.py --cfg job` prints them. ppo=paper is Table III exactly.
defaults:
  - base
  - _self_
