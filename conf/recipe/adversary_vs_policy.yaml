# @package _global_
# train=adversary_vs_policy trains one run (recipe=single).
defaults:
  - single
