# Evaluation adversary: trained against the fixed switched UIC controller (paper IV-A).
# The rest is train/base (cz150_marl.training.config.TrainConfig); see train/rarl.yaml.
# train.uic_controllers: the UIC controller set (.npz); empty = the one shipped with the package.
defaults:
  - base
  - _self_

mode: adversary_vs_uic
