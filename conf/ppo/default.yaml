# PPO recipe of this project (docs/learning.md): Table III with gamma 0.995.
# Mirrors cz150_marl.training.config.PPOConfig. ppo=paper is Table III exactly.
lr: 3.0e-4              # Adam learning rate
adam_eps: 1.0e-5        # SB3's Adam epsilon
n_steps: 2048           # rollout steps per env per update
minibatch_size: 64      # "batch size" in Table III
n_epochs: 10
gamma: 0.995            # departure: ~8 s horizon (paper 0.99, ~4 s)
gae_lambda: 0.95        # GAE parameter
clip_epsilon: 0.2       # clip range
ent_coef: 0.0           # entropy coefficient
vf_coef: 0.5            # value loss coefficient (MSE)
max_grad_norm: 0.5      # gradient clipping
normalize_advantage: true   # per minibatch, as SB3
separate_grad_clip: false   # one global norm (SB3); true clips actor and critic separately
hidden: [64, 64]        # actor and critic MLPs, tanh
log_std_init: 0.0       # initial log std (SB3 default)
lr_schedule: constant    # constant | linear (lr * (1 - iteration / n_iter))
