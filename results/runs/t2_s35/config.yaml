aircraft:
  mass: 4.9
  cbar: 0.32
  span: 2.12
  area: 0.68
  d_prop: 0.406
  jxx: 0.546
  jyy: 0.43
  jzz: 0.801
  jxz: 0.066
  g: 9.81
  j0: 2.0
  rho_sl: 1.225
  field_elevation: 630.0
  constant_density: false
  aero:
    cx_alpha2: 3.82
    cx_j: 0.111
    cx_j2: 0.0575
    cx_de_alpha: 1.08
    cx_0: -0.0068
    cy_beta: -0.613
    cy_p: -0.136
    cy_r: -0.284
    cy_da: -0.131
    cy_dr: 0.0481
    cy_0: 0.0214
    cz_alpha: -4.925
    cz_q: 16.9
    cz_de: -0.161
    cz_0: 0.0296
    cl_beta: -0.053
    cl_p: -0.215
    cl_r: 0.0326
    cl_da: -0.0758
    cl_0: -0.0002
    cm_alpha: -0.356
    cm_alpha3: 1.85
    cm_q: -1.59
    cm_de: -0.197
    cm_q_de: 9.71
    cm_0: 0.034
    cn_beta: 0.039
    cn_p: 0.0047
    cn_r: -0.0991
    cn_da: 0.015
    cn_dr: -0.0259
    cn_0: 4.0e-05
  actuators:
    pwm_coeffs_elevator:
    - -0.887
    - 0.0721
    - -9.54e-06
    - -8.24e-08
    pwm_coeffs_aileron:
    - -0.256
    - -0.0624
    - 1.08e-08
    - -3.98e-08
    pwm_coeffs_rudder:
    - -0.74
    - 0.116
    - 7.58e-06
    - -2.72e-07
    pwm_coeffs_throttle:
    - 2910.0
    - 6560.0
    pwm_limits_elevator:
    - -400.0
    - 400.0
    pwm_limits_aileron:
    - -400.0
    - 400.0
    pwm_limits_rudder:
    - -300.0
    - 300.0
    pwm_limits_throttle:
    - 0.0
    - 1.0
    tau_elevator: 0.071
    tau_aileron: 0.083
    tau_rudder: 0.071
    tau_throttle: 0.082
  uncertainty:
    delta_min:
    - -0.0258
    - -0.051
    - -0.0872
    - -0.0204
    - -0.033
    - -0.0084
    delta_max:
    - 0.0258
    - 0.051
    - 0.0872
    - 0.0204
    - 0.033
    - 0.0084
    rate_min:
    - -0.018
    - -0.0289
    - -0.0598
    - -0.0128
    - -0.0299
    - -0.0044
    rate_max:
    - 0.0175
    - 0.0287
    - 0.0606
    - 0.0128
    - 0.0299
    - 0.0044
    rate_per: second
    initial: uniform
env:
  dt: 0.04
  airspeed: 21.0
  kappas:
  - -0.02
  - -0.012
  - 0.012
  - 0.02
  gammas:
  - -0.21
  - -0.11
  - 0.0
  - 0.11
  - 0.21
  action_half_range:
  - 0.4
  - 0.4
  - 0.4
  - 60.0
  path_ds: 0.5
  window_back: 3.0
  window_ahead: 15.0
  observation: ground_velocity
  tracking_scale:
  - 1.0
  - 1.0
  - 1.0
  - 10.0
  - 0.5
  - 0.5
  - 3.141592653589793
  - 10.0
  - 10.0
  - 10.0
  - 10.0
  - 10.0
  - 10.0
  ground_velocity_scale:
  - 5.0
  - 5.0
  - 5.0
  air_data: false
  air_data_scale:
  - 0.35
  - 0.35
  alpha_limiter: false
  alpha_limit_deg: 12.0
  alpha_limit_gain: 8.0
  speed_protection: false
  protect_airspeed: 12.0
  protect_airspeed_gain: 30.0
  bank_limiter: false
  bank_limit_deg: 60.0
  bank_limit_gain: 2.0
  bank_limit_trimmed: false
  pitch_limiter: false
  pitch_limit_deg: 40.0
  pitch_limit_gain: 4.0
  attitude_lead: 0.0
  wind_reference: 'off'
  turn_lead: 0.0
  turn_blend: 0.0
  path_preview: false
  preview_scale: 100.0
  oracle_delta_c: false
  path_integrator: false
  path_integral_gain: 0.05
  auto_trim: false
  auto_trim_tau: 5.0
  auto_trim_channels:
  - dE
  - dA
  - dR
  - dT
  auto_trim_limit: 1.0
  path_integral_limit: 10.0
  integral_channels: []
  integral_tau: 5.0
  integral_mode: filter
  integral_scale: []
  obs_squash: clip
  kappa_weights: []
  stochastic_dwell: 0.0
  dwell_time: 10.0
  dwell_roll_yaw_same: null
  attitude_margin_deg: 0.0
  airspeed_margin: 0.0
  disturbances:
    wind: true
    wind_speed:
    - 3.0
    - 7.0
    wind_heading:
    - 0.0
    - 360.0
    turbulence: true
    w20: 30.0
    turbulence_height: 100.0
    turbulence_airspeed: 21.0
    sensor_noise: true
    sensor_std:
    - 0.01
    - 0.01
    - 0.01
    - 2.0
    - 0.01
    - 0.01
    - 0.1
    - 0.03
    - 0.03
    - 0.01
    - 0.03
    - 0.03
    - 0.03
    gps_velocity_std:
    - 0.1
    - 0.1
    - 0.2
    air_data_std:
    - 0.0175
    - 0.0175
    max_delay: 1
  reward:
    k1_rates: 0.1
    k2_rates: 1.0
    k1_attitude: 0.2
    k2_attitude: 5.0
    k1_position: 0.5
    k2_position: 0.37
    k1_airspeed: 0.0
    k2_airspeed: 0.5
    k_path: 0.0
    k_excess: 0.0
    excess_from: 4.0
    blend_length: 0.0
    k3: 0.05
    k4: 0.2
    margin_eps: 1.0e-06
    termination_penalty: 0.0
  termination:
    max_path_error: 50.0
    min_airspeed: 8.0
    max_airspeed: 40.0
    max_roll_deg: 85.0
    max_pitch_deg: 60.0
  initial_offset:
    position: 1.0
    velocity: 0.5
    attitude: 0.02
    rates: 0.02
  dtype: float32
train:
  mode: rarl
  n_iter: 500
  n_envs: 8
  device: cpu
  compile_env: true
  compile_update: true
  compile_policy: true
  save_every: 10
  uic_controllers: ''
  num_threads: 1
  adversary_share: 1.0
  eval_every: 10
  eval_trials: 20
  select_best: false
  disturbance_scale: 1.0
  uncertainty_scale: 1.0
  uncertainty_scale_from: 0
  population: 1
  population_workers: 0
  population_policy: best
  init_from: ''
  opponents: []
  validation_adversary: ''
  flight_computer: ''
  mirror_policy: false
ppo:
  lr: 0.0003
  adam_eps: 1.0e-05
  n_steps: 2048
  minibatch_size: 64
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  clip_epsilon: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_advantage: true
  separate_grad_clip: false
  hidden:
  - 64
  - 64
  log_std_init: 0.0
  lr_schedule: constant
  smoothness: 0.0
  smoothness_sigma: 0.05
  critic_observation: observation
logging:
  csv: true
  tensorboard: true
  progress: false
seed: 35
resume: true
stages:
- name: stage1
  share: 0.1
  overrides:
  - experiment=robust_start
- name: stage2
  share: 0.7
  overrides:
  - experiment=robust
- name: stage3
  share: 0.2
  start: last
  overrides:
  - experiment=robust_trim
  - env.auto_trim_limit=0.8
  - env.auto_trim_tau=2.5
  - env.wind_reference=reward
name: rarl
