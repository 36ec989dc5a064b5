# @package _global_
# Stage 3 of the robust recipe (docs/learning.md, section 5, "An integrating trim";
# results/runs/trimbank_he47_s<S>): 200 more RARL iterations of stage 2 (experiment=robust)
# from its iterate 500, which the user names with
# train.init_from=<stage-2 run>/checkpoints/iter_0500.pt, with an integrating trim on the
# aileron command (env.auto_trim: tau 5 s, at most half the aileron's half range) and a
# bank-angle protection (env.bank_limiter) in the flight computer, and the elevator's action
# map widened to 0.47 rad so that it reaches the nose-up command limit, in training and, since
# both are part of the aircraft interface, at evaluation. The delivered policy is the last
# iterate (the one measured). Fly it with evaluate.py's protection=env integrator=env
# overrides plus env.bank_limiter=true (README, "Learning to fly").
defaults:
  - robust
  - _self_
train:
  n_iter: 200
  flight_computer: recommended   # recorded: evaluate.py and the export warn when it is not flown
  mirror_policy: true             # deliver the mirror-averaged policy (docs/learning.md, section 5)
env:
  action_half_range: [0.47, 0.55, 0.55, 60.0]
  auto_trim: true
  auto_trim_channels: [dA]
  auto_trim_limit: 0.5
  bank_limiter: true
