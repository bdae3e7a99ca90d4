# Thesis tracking design at 12.5 m/s (Table 5.23, dT_D 0.1 s): linear MPC, T_H 4 s, T_C 2 s, w_alpha 100,
# w_beta 0, 8 s. The thesis called the case unsolved (it oscillates about the reference).
# Thesis: pitch RMSE 0.170 deg, CE 2.322 deg. Ours: 0.175 / 2.263 (kernels: exact gives 0.163 / 2.337).
name: u12p5_tracking_thesis
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 8.0
reference: [{t: 0.0, pitch_deg: 1.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 4.0
    control_horizon: 2.0
    node_spacing: 0.1
    w_pitch: 100
    w_flap: 0
    first_node: hold
    pad_to: null
    integral: null
    terminal_cost: null
active: mpc
switches: []
