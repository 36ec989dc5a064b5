# Local parallel sweeps: python train.py -m hydra/launcher=local seed=0,1,2,3
defaults:
  - joblib
n_jobs: 2        # parallel runs (one per core is about right: each run uses ~1 core)
backend: loky
