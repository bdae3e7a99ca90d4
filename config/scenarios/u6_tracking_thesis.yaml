# Thesis final tracking design at 6 m/s (Table 5.18): third-order Volterra model, padded to 4 s,
# T_H 4 s, T_C 0.5 s, dT_D 1 s, w_alpha 100, w_beta 0, 8 s.
# Thesis: pitch RMSE 0.235 deg, CE 6.622 deg. Ours: 0.238 / 6.521 (kernels: exact gives 0.237 / 6.583).
name: u6_tracking_thesis
plant: {airspeed: 6.0, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 8.0
reference: [{t: 0.0, pitch_deg: 1.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u6_order3.npz
    order: 3
    horizon: 4.0
    control_horizon: 0.5
    node_spacing: 1.0
    w_pitch: 100
    w_flap: 0
    first_node: hold
    pad_to: 4.0
    integral: null
    terminal_cost: null
active: mpc
switches: []
