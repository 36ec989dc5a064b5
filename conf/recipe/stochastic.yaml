# @package _global_
# train=stochastic trains one run (recipe=single).
defaults:
  - single
