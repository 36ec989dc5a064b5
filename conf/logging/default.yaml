# Outputs: metrics.csv, tb/ event files (needs the `log` extra), tqdm bar. The defaults are those
# of cz150_marl.training.config.LoggingConfig (logging/base); `python train.py --cfg job`.
defaults:
  - base
  - _self_
