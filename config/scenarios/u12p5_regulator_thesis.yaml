# Thesis final regulator design at 12.5 m/s (Tables 5.21-5.22): linear MPC (V0 + V1 identified over a
# 4 s window), T_H 4 s, T_C 2 s, dT_D 0.1 s, w_alpha 90, w_beta 10.
# Thesis: pitch RMSE 0.407 deg, CE 1.429 deg. This does NOT reproduce (no weight convention tried does;
# 0.407 is below the physical limit 0.529 deg of this case). Ours: 0.595 / 0.608.
name: u12p5_regulator_thesis
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 4.0
    control_horizon: 2.0
    node_spacing: 0.1
    w_pitch: 90
    w_flap: 10
    first_node: hold
    pad_to: null
    integral: null
    terminal_cost: null
active: mpc
switches: []
