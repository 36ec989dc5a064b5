# A best response: an adversary trained against the frozen aircraft policy of a trained run.
#   python train.py train=adversary_vs_policy 'train.opponents=[<run dir or checkpoint>]' \
#       <that run's env overrides>
# The env must give the frozen aircraft the observation it was trained with (same env.*
# options). Such a run never serves as the evaluation adversary (docs/evaluation.md). The
# rest is train/base (cz150_marl.training.config.TrainConfig); see train/rarl.yaml.
defaults:
  - base
  - _self_

mode: adversary_vs_policy
