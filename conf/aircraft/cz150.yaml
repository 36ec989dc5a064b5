# CZ-150 (E-flite Carbon-Z Cessna 150T) — paper appendix, Tables V-VII, plus this project's settings (docs/modelling.md, Aircraft model).
# Mirrors cz150_marl.aircraft.AircraftParams; a test keeps the two identical.
mass: 4.90            # kg, vehicle mass m
cbar: 0.320           # m, mean aerodynamic chord
span: 2.12            # m, wingspan b
area: 0.680           # m^2, wing reference area S
d_prop: 0.406         # m, propeller diameter D_prop
jxx: 0.546            # kg m^2
jyy: 0.430            # kg m^2
jzz: 0.801            # kg m^2
jxz: 0.066            # kg m^2; J = [[Jxx,0,-Jxz],[0,Jyy,0],[-Jxz,0,Jzz]] (Jxz = +0.066, docs/modelling.md)
g: 9.81               # m/s^2
# docs/modelling.md: the printed C_X misses the propeller centring Jc = J - J0 used by the authors' code.
# Without it (j0: 0.0, the printed formula) there is no usable trim: descending trims need the
# motor turning backwards and straight flight needs 2.2 rev/s.
j0: 2.0               # -, advance-ratio centring J0
# docs/modelling.md: ISA troposphere density at H0 + h, h = -z; rho(h=0) = 1.1526 kg/m^3.
rho_sl: 1.225         # kg/m^3, ISA sea-level density
field_elevation: 630.0  # m, H0, field elevation the authors simulate at
constant_density: false # bool, hold rho at its h = 0 value (exact trims when climbing)

aero:                 # Table VI, nondimensional; regressors in rad, hats = rate * length / (2 V_r)
  cx_alpha2: 3.82     # C_X per alpha^2
  cx_j: 0.111         # C_X per Jc
  cx_j2: 0.0575       # C_X per Jc^2
  cx_de_alpha: 1.08   # C_X per dE * alpha
  cx_0: -0.00680      # C_X offset
  cy_beta: -0.613     # C_Y per beta
  cy_p: -0.136        # C_Y per p_hat
  cy_r: -0.284        # C_Y per r_hat
  cy_da: -0.131       # C_Y per dA
  cy_dr: 0.0481       # C_Y per dR
  cy_0: 0.0214        # C_Y offset
  cz_alpha: -4.925    # C_Z per alpha
  cz_q: 16.9          # C_Z per q_hat
  cz_de: -0.161       # C_Z per dE
  cz_0: 0.0296        # C_Z offset
  cl_beta: -0.0530    # C_L (roll) per beta
  cl_p: -0.215        # C_L per p_hat
  cl_r: 0.0326        # C_L per r_hat
  cl_da: -0.0758      # C_L per dA
  cl_0: -0.0002       # C_L offset
  cm_alpha: -0.356    # C_M (pitch) per alpha
  cm_alpha3: 1.85     # C_M per alpha^3
  cm_q: -1.59         # C_M per q_hat
  cm_de: -0.197       # C_M per dE
  cm_q_de: 9.71       # C_M per q_hat * dE
  cm_0: 0.0340        # C_M offset
  cn_beta: 0.0390     # C_N (yaw) per beta
  cn_p: 0.00470       # C_N per p_hat
  cn_r: -0.0991       # C_N per r_hat
  cn_da: 0.0150       # C_N per dA
  cn_dr: -0.0259      # C_N per dR
  cn_0: 0.00004       # C_N offset

actuators:            # Table VII; surfaces: rad = pi/180 * sum c_k pwm^k (pwm in centred us)
  pwm_coeffs_elevator: [-8.87e-1, 7.21e-2, -9.54e-6, -8.24e-8]  # [c0, c1, c2, c3], deg per us^k
  pwm_coeffs_aileron: [-2.56e-1, -6.24e-2, 1.08e-8, -3.98e-8]   # [c0, c1, c2, c3], deg per us^k
  pwm_coeffs_rudder: [-7.40e-1, 1.16e-1, 7.58e-6, -2.72e-7]     # [c0, c1, c2, c3], deg per us^k
  pwm_coeffs_throttle: [2.91e3, 6.56e3]   # [c0, c1], rpm; rev/s = (c1 pwm + c0) / 60, pwm in [0, 1]
  # authors' settings (docs/modelling.md): servo ranges 1100-1900 us (E, A) and 1200-1800 us (R), centred.
  pwm_limits_elevator: [-400.0, 400.0]    # us
  pwm_limits_aileron: [-400.0, 400.0]     # us
  pwm_limits_rudder: [-300.0, 300.0]      # us
  pwm_limits_throttle: [0.0, 1.0]         # normalised
  tau_elevator: 0.071   # s, first-order lag
  tau_aileron: 0.083    # s
  tau_rudder: 0.071     # s
  tau_throttle: 0.082   # s

uncertainty:          # appendix, from system identification; order X, Y, Z, L, M, N
  delta_min: [-0.0258, -0.0510, -0.0872, -0.0204, -0.0330, -0.0084]  # Delta_C^- (amplitude)
  delta_max: [0.0258, 0.0510, 0.0872, 0.0204, 0.0330, 0.0084]        # Delta_C^+
  rate_min: [-0.0180, -0.0289, -0.0598, -0.0128, -0.0299, -0.0044]   # nu_C^- (1/s: per-step change <= nu dt)
  rate_max: [0.0175, 0.0287, 0.0606, 0.0128, 0.0299, 0.0044]         # nu_C^+
  rate_per: second      # 'step' applies nu per 0.04 s step (a much harsher game)
  initial: uniform      # Delta_C_0 uniform in the amplitude box; 'zero' starts at 0
