# Aircraft-vs-adversary game (docs/modelling.md). Mirrors cz150_marl.envs.config.EnvConfig.
# env.uncertainty is set by train.mode (rarl: adversarial, stochastic: stochastic).
dt: 0.04                  # s, RK4 and control step
airspeed: 21.0            # m/s, trim airspeed V_r,nom
kappas: [-0.02, -0.012, 0.012, 0.02]   # 1/m, K_ref
gammas: [-0.21, -0.11, 0.0, 0.11, 0.21] # rad, Gamma_ref
action_half_range: [0.4, 0.4, 0.4, 60.0]  # rad, rad, rad, rev/s per unit aircraft action
path_ds: 0.5              # m, spacing of the path table
window_back: 3.0          # m, virtual vehicle may move back at most this far
window_ahead: 15.0        # m, search window ahead of the previous arc length
observation: ground_velocity  # aircraft observation: paper (27) | ground_velocity (27 + GPS 3)
# observation scales (x / scale, clipped to [-1, 1]): p q r (rad/s), V_r (m/s), phi theta psi
# (rad), along cross down (m, path frame), f_b (m/s^2); then the ground velocity (m/s)
tracking_scale: [1.0, 1.0, 1.0, 10.0, 0.5, 0.5, 3.141592653589793, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
ground_velocity_scale: [5.0, 5.0, 5.0]
# filtered tracking errors the aircraft also observes (docs/modelling.md, Observation); [] = off
integral_channels: []     # names of the tracking errors, e.g. [V_r, cross, down]
integral_tau: 5.0         # s, filter time constant (moving average of the measured error)
integral_scale: []        # per channel; [] = the channel's tracking scale
kappa_weights: []         # reset frequency of each kappas entry ([] = uniform); evaluation is uniform
dtype: float32            # simulation dtype
disturbances:
  wind: true              # steady wind per episode
  wind_speed: [3.0, 7.0]  # m/s, uniform magnitude
  wind_heading: [0.0, 360.0]  # deg, uniform direction the wind blows towards
  turbulence: true        # Dryden gusts (MIL-F-8785C low altitude)
  w20: 30.0               # kt, wind at 20 ft (30 = moderate)
  turbulence_height: 100.0    # m, nominal height for the Dryden parameters
  turbulence_airspeed: 21.0   # m/s, nominal airspeed for the Dryden filters
  sensor_noise: true      # Gaussian noise on what the controllers observe
  # std of p q r (rad/s), V_r (m/s), phi theta psi (rad), x y z (m), f_b (m/s^2)
  sensor_std: [0.01, 0.01, 0.01, 2.0, 0.01, 0.01, 0.1, 0.03, 0.03, 0.01, 0.03, 0.03, 0.03]
  gps_velocity_std: [0.1, 0.1, 0.2]  # m/s, GPS ground-velocity noise, N E D
  max_delay: 1            # steps, input delay drawn uniformly from 0..max_delay
reward:                   # paper III-D
  k1_rates: 0.1
  k2_rates: 1.0           # 1/(rad/s)
  k1_attitude: 0.2
  k2_attitude: 5.0        # 1/rad
  k1_position: 0.5
  k2_position: 0.37       # 1/m
  k1_airspeed: 0.0        # airspeed term (not in the paper; 0 = off)
  k2_airspeed: 0.5        # 1/(m/s)
  k3: 0.05                # log control-margin barrier
  k4: 0.2                 # command-rate penalty (commands normalised per channel)
  margin_eps: 1.0e-6
  termination_penalty: 0.0   # subtracted on an early end (failure); 0 = paper (docs/learning.md)
termination:              # docs/modelling.md, Reset and termination
  max_path_error: 50.0    # m
  min_airspeed: 8.0       # m/s
  max_airspeed: 40.0      # m/s
  max_roll_deg: 85.0      # deg
  max_pitch_deg: 60.0     # deg
initial_offset:           # std of the random offset from the first trim at reset
  position: 1.0           # m
  velocity: 0.5           # m/s
  attitude: 0.02          # rad
  rates: 0.02             # rad/s
