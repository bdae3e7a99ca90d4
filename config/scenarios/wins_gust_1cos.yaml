# Where MPC wins: a 1-cosine vertical gust (W = 1 m/s, H = 5 m: 0.8 s long at 12.5 m/s) from rest at the
# flutter speed, nonlinear plant, regulating the pitch to 0 (docs/gust.md).
# The Volterra MPC (the demo's identified linear kernels, re-solved every step, w_flap 2) without and with gust
# preview (the known gust ahead in its prediction), and the LQR (discrete LQI) of the demo.
# Measured (in process): pitch RMSE / peak |pitch| / CE, deg: volterra_mpc 0.0793 / 0.3103 / 1.2542,
# volterra_mpc_preview 0.0439 / 0.1740 / 1.1438 (peak 44 % lower), lqr 0.1037 / 0.3598 / 1.2716.
# Command: aeroelastic run config/scenarios/wins_gust_1cos.yaml --set active=<controller> --json (RMSE, CE);
# peak |pitch| and every controller: the command of docs/gust.md, Measured.
name: wins_gust_1cos
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 5.0
reference: [{t: 0.0, pitch_deg: 0.0}]
disturbance: {type: one_minus_cosine, w_m_s: 1.0, gradient_m: 5.0, t_start: 1.0}
controllers:
  volterra_mpc:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 2.0
    control_horizon: 0.01
    node_spacing: 0.05
    w_pitch: 100
    w_flap: 2
    first_node: free
    time_limit: 0.5
  volterra_mpc_preview:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 2.0
    control_horizon: 0.01
    node_spacing: 0.05
    w_pitch: 100
    w_flap: 2
    first_node: free
    time_limit: 0.5
    gust_preview: true
  lqr:
    type: lqr
    design: discrete
    q_method: 1
    qmax: {plunge: 0.01, pitch_deg: 1.0, plunge_rate: 1.0, pitch_rate_deg_s: 10.0}
    r_pitch_deg: 5.0
    tracking: integral
active: volterra_mpc
timing: lockstep
