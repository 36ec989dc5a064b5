# Stochastic-uncertainty baseline: aircraft only, Delta_C driven by uniform random rates.
mode: stochastic
n_iter: 100             # N_iter (paper: 100, 500, 1000)
n_envs: 8               # parallel environments
device: cpu
compile_env: true       # torch.compile the simulator step (~60 s once, cached on disk)
compile_update: true    # torch.compile the PPO minibatch update
compile_policy: true    # torch.compile the collector's policy (both actors)
save_every: 10          # keep checkpoints/iter_XXXX.pt every this many iterations
adversary_share: 1.0     # rarl: share of envs facing the adversary in the aircraft's phase
eval_every: 10          # learning curve: fly eval_trials fixed trials every this many iterations
eval_trials: 20         # (stochastic, full disturbances, patterns cycled); 0 = off
num_threads: 1          # torch threads; 1 is fastest at 8 envs / minibatch 64 (0 = torch default)
uic_controllers: ""     # only for adversary_vs_uic
