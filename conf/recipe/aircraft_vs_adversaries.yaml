# @package _global_
# train=aircraft_vs_adversaries trains one run (recipe=single).
defaults:
  - single
