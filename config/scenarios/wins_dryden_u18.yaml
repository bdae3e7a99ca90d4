# Where MPC wins: Dryden vertical turbulence (sigma_w = 0.5 m/s, L_w = 10 m, seed 1) over 60 s at 18 m/s,
# nonlinear plant, from rest, regulating the pitch to 0 (docs/gust.md). The seed fixes the turbulence to the
# bit (in process and in lockstep ROS runs alike).
# Controllers: the envelope's Volterra MPC (the shipped kernel schedule, 18 m/s entry: horizon 0.48 s, terminal cost),
# the same with gust preview (the turbulence ahead known, as from a lidar), and the demo's LQR (discrete LQI).
# Measured (in process): pitch RMSE / peak |pitch| / CE, deg: volterra_mpc 0.3416 / 1.1956 / 2.7932,
# volterra_mpc_preview 0.0056 / 0.1711 / 2.1338, lqr 0.3689 / 1.2582 / 2.1211.
# Command: aeroelastic run config/scenarios/wins_dryden_u18.yaml --set active=<controller> --json (RMSE, CE);
# peak |pitch| and every controller: the command of docs/gust.md, Measured.
name: wins_dryden_u18
plant: {airspeed: 18, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 60.0
reference: [{t: 0.0, pitch_deg: 0.0}]
disturbance: {type: dryden, sigma_m_s: 0.5, length_m: 10.0, seed: 1}
controllers:
  volterra_mpc:
    type: volterra_mpc
    kernels: config/kernels/schedule
    order: 1
    horizon: 0.48
    control_horizon: 0.01
    node_spacing: 0.03
    w_pitch: 100
    w_flap: 0
    first_node: free
    terminal_cost: 1.0
    time_limit: 1.0
  volterra_mpc_preview:
    type: volterra_mpc
    kernels: config/kernels/schedule
    order: 1
    horizon: 0.48
    control_horizon: 0.01
    node_spacing: 0.03
    w_pitch: 100
    w_flap: 0
    first_node: free
    terminal_cost: 1.0
    time_limit: 1.0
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
