# RARL (paper Algorithm 1): aircraft update with the adversary frozen, then adversary update.
# Every train default (N_iter 100, 8 envs, compile, eval...) is in
# cz150_marl.training.config.TrainConfig (train/base); `python train.py --cfg job` prints them.
defaults:
  - base
  - _self_

mode: rarl
