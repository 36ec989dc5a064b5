# @package _global_
# Stage 1 of the robust recipe (docs/learning.md, section 5; results/runs/robust_hr55dw_s<S>):
# the quick recipe as one run (no population) with the aileron and rudder action map widened
# to 0.55 rad (it then reaches the command limits, about 0.48 rad) and half of the stochastic
# training episodes following the dwell process (Delta_C heads for a corner and holds it).
# Stage 2, experiment=robust, starts from this run: train.init_from=<this run's directory>.
defaults:
  - quick
  - _self_
train:
  population: 1
env:
  action_half_range: [0.4, 0.55, 0.55, 60.0]
  stochastic_dwell: 0.5
