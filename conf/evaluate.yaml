# cz150-marl evaluation (paper IV; metrics: docs/modelling.md).
#   python evaluate.py runs=[multirun/rarl,multirun/stochastic] baselines=[uic]
# Every default (runs, baselines, conditions, n_trials = 1000, adversary, example, ...) is a
# default of cz150_marl.evaluation.config.EvalConfig (units and meaning in its docstrings),
# stored by cz150_marl.config_store as base_evaluate; `python evaluate.py --cfg job` prints them.
defaults:
  - aircraft: cz150
  - env: default          # evaluation environment; env.uncertainty is set per condition
  - base_evaluate
  # a named flight computer (cz150_marl.envs.config.FLIGHT_COMPUTERS), e.g.
  # flight_computer=recommended: how results/runs/ensemble_greedy6 is flown
  - flight_computer: null
  - override hydra/job_logging: default
  - _self_

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
