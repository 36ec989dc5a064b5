# PPO hyperparameters, paper Table III (+ SB3 defaults the paper relied on).
lr: 3.0e-4              # Adam learning rate
adam_eps: 1.0e-5        # SB3's Adam epsilon
n_steps: 2048           # rollout steps per env per update
minibatch_size: 64      # "batch size" in Table III
n_epochs: 10
gamma: 0.99             # discount factor
gae_lambda: 0.95        # GAE parameter
clip_epsilon: 0.2       # clip range
ent_coef: 0.0           # entropy coefficient
vf_coef: 0.5            # value loss coefficient (MSE)
max_grad_norm: 0.5      # gradient clipping
normalize_advantage: true   # per minibatch, as SB3
hidden: [64, 64]        # actor and critic MLPs, tanh
log_std_init: 0.0       # state-independent log std
separate_grad_clip: false   # one global gradient norm over actor and critic (SB3)
lr_schedule: constant    # constant | linear (lr * (1 - iteration / n_iter))
