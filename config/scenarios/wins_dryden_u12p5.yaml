# Where MPC wins: Dryden vertical turbulence (sigma_w = 0.5 m/s, L_w = 10 m, seed 1) over 60 s at 12.5 m/s,
# nonlinear plant, from rest, regulating the pitch to 0 (docs/gust.md). The seed fixes the turbulence to the
# bit (in process and in lockstep ROS runs alike).
# Controllers: the demo's Volterra MPC (identified linear kernels at 12.5 m/s, horizon 2 s, re-solved every step, w_flap 2),
# the same with gust preview (the turbulence ahead known, as from a lidar), and the demo's LQR (discrete LQI).
# Measured (in process): pitch RMSE / peak |pitch| / CE, deg: volterra_mpc 0.1748 / 0.6633 / 2.6581,
# volterra_mpc_preview 0.1083 / 0.3424 / 2.3364, lqr 0.1875 / 0.6882 / 2.6580.
# Command: aeroelastic run config/scenarios/wins_dryden_u12p5.yaml --set active=<controller> --json (RMSE, CE);
# peak |pitch| and every controller: the command of docs/gust.md, Measured.
name: wins_dryden_u12p5
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 60.0
reference: [{t: 0.0, pitch_deg: 0.0}]
disturbance: {type: dryden, sigma_m_s: 0.5, length_m: 10.0, seed: 1}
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
