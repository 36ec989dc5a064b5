# @package _global_
# train=adversary_vs_uic trains one run (recipe=single).
defaults:
  - single
