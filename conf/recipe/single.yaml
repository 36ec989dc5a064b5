# @package _global_
# One run of train.mode with the config's own settings (no stages): what every train mode
# other than rarl trains (recipe/<mode>.yaml), what every experiment preset but robust_staged
# trains, and `python train.py recipe=single`: RARL-100 at the paper's shape with the project's
# PPO and observation (the dataclass defaults).
