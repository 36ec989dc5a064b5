# @package _global_
# What `python train.py` trains (train=rarl with no experiment named): the robust recipe's
# three stages as one staged run (docs/training.md, "Staged runs"; docs/learning.md, section 5,
# "Where the budget's iterations go"), chosen by the measurements of docs/learning.md
# (section 3, "The default of train.py"): train.n_iter (500, T2's budget) split 10 / 70 / 20 %
# between experiment=robust_start (stochastic), experiment=robust (RARL, from stage 1's best
# iterate) and experiment=robust_trim (RARL with the integrating trim and the limiters, from
# stage 2's last iterate) with the stage-3 trim and reward of the best shipped stage-3 runs.
# At 500 iterations this is what benchmarks/t2_check.py trains (50 + 350 + 100). Every other
# command-line override reaches every stage. Stage 3 delivers the aircraft's policy
# mirror-averaged (train.mirror_policy, set by experiment=robust_trim; docs/training.md).
# Fly it with evaluate.py flight_computer=recommended.
# recipe=single trains one RARL run of the config's own settings instead.
train:
  n_iter: 500
stages:
  - name: stage1
    share: 0.1
    overrides: [experiment=robust_start]
  - name: stage2
    share: 0.7
    overrides: [experiment=robust]
  - name: stage3
    share: 0.2
    start: last
    overrides: [experiment=robust_trim, env.auto_trim_limit=0.8, env.auto_trim_tau=2.5,
                env.wind_reference=reward]
