# The aircraft trained against frozen adversaries (e.g. adversary_vs_policy runs), each in an
# equal block of the first round(adversary_share * n_envs) envs; the other envs draw Delta_C
# stochastically:
#   python train.py train=aircraft_vs_adversaries 'train.opponents=[<adv run>,<adv run>]' \
#       train.adversary_share=0.5 train.init_from=<aircraft run>
# (docs/training.md, "Training against frozen opponents"). The rest is train/base
# (cz150_marl.training.config.TrainConfig); see train/rarl.yaml.
defaults:
  - base
  - _self_

mode: aircraft_vs_adversaries
