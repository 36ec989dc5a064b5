# @package _global_
# The paper's exact setting: Table III (ppo=paper) and the paper's 27-channel observation
# (no GPS ground velocity) with the position scale 50 m. `python train.py experiment=paper`
# is RARL-100 of the paper.
defaults:
  - override /ppo: paper
  - override /recipe: single
env:
  observation: paper
  # the project's earlier observation scales (position 50 m; the paper prints none)
  tracking_scale: [1.0, 1.0, 1.0, 10.0, 0.5, 0.5, 3.141592653589793, 50.0, 50.0, 50.0, 10.0, 10.0, 10.0]
