# cz150-marl evaluation (paper IV; metrics: docs/modelling.md). Mirrors cz150_marl.evaluation.config.EvalConfig.
#   python evaluate.py runs=[multirun/rarl,multirun/stochastic] baselines=[uic]
defaults:
  - aircraft: cz150
  - env: default          # evaluation environment; env.uncertainty is set per condition
  - override hydra/job_logging: default
  - _self_

runs: []                  # run dirs, or folders (multirun dirs) searched for run dirs
baselines: [uic]          # named baselines: uic (uic:<path> for a controller set), zero
checkpoint: final         # final | last | iter_XXXX | <file>: which weights of each run
conditions: [stochastic, adversarial]   # and/or none (no Delta_C, diagnosis)
n_trials: 1000            # trials per controller and condition (paper: 1000)
base_seed: 1000000        # trial k = episode 0 of env seed base_seed + k (common random numbers)
patterns: random          # random: drawn from the trial's seed | cycle: trial k flies k mod 20
batch_size: 500           # simulation slots (trials refill slots as they finish)
device: cpu
compile: true             # torch.compile the env step (once per condition and batch size)
threads: 1                # torch CPU threads (1: fastest on a shared 2-core machine), 0 = default
progress: true            # tqdm bar over controllers x conditions x trials
figures: true             # PNG figures

adversary:                # evaluation adversary, trained against UIC (paper IV-A)
  run: ""                 # its run dir; empty = find it (inputs, then search folders)
  checkpoint: final
  search: [outputs/adversary_vs_uic, multirun/adversary_vs_uic]
  make: false             # train one if none is found: python train.py train=adversary_vs_uic
  make_overrides: []
  make_dir: outputs/adversary_vs_uic/train=adversary_vs_uic

example:                  # example episode (Figs. 3-4)
  enabled: true
  pattern: [0.02, 0.21]   # (kappa, gamma)
  condition: adversarial
  trial: 0                # its seed is base_seed + trial
  controllers: []         # names or groups; empty = best RL controller + baselines except zero

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
