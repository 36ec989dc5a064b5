# @package _global_
# The robust recipe's three stages as one run: what `python train.py` trains with no experiment
# named (conf/recipe/rarl.yaml holds the stages; docs/training.md, "Staged runs"), kept as a
# preset so that the commands that name it (results/runs/t2_s14-19 were trained as
# `python train.py experiment=robust_staged seed=S`) compose as they were trained.
# Fly it with evaluate.py flight_computer=recommended.
defaults:
  - override /train: rarl
  - override /recipe: rarl
