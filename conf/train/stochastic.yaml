# Stochastic-uncertainty baseline: aircraft only, Delta_C driven by uniform random rates.
# The rest is train/base (cz150_marl.training.config.TrainConfig); see train/rarl.yaml.
defaults:
  - base
  - _self_

mode: stochastic
