# Our best tracking design at 12.5 m/s: identified linear model, T_H 2 s, dT_D 0.05 s, re-solved every step,
# free first node, offset-free by a disturbance state (docs/offset_free.md; with integral: 2 instead, 0.126 deg).
# The thesis's linear MPC oscillated +-0.2 deg here. Physical limit 0.1173 deg (aeroelastic limit). Measured:
# RMSE 0.1191 deg at CE 2.63 deg, mean error over the last 1 s -0.0005 deg, peak-to-peak over the last 2 s 0.0000 deg.
name: u12p5_tracking_best
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 8.0
reference: [{t: 0.0, pitch_deg: 1.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 2.0
    control_horizon: 0.01
    node_spacing: 0.05
    w_pitch: 100
    w_flap: 0
    first_node: free
    pad_to: null
    integral: null
    offset_free: true
    terminal_cost: null
active: mpc
switches: []
