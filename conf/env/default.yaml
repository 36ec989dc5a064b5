# Aircraft-vs-adversary game (docs/modelling.md). The defaults are those of
# cz150_marl.envs.config.EnvConfig and its nested configs (units in their docstrings), stored by
# cz150_marl.config_store as env/base; `python train.py --cfg job` prints them all.
# env.uncertainty is set by train.mode (rarl: adversarial, stochastic: stochastic).
defaults:
  - base
  - _self_
