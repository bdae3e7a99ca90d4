# Our best tracking design at 6 m/s: identified third-order model, T_H 2 s (the V2/V3 memory), dT_D 0.05 s,
# re-solved every step, free first node, offset-free by a disturbance state (docs/offset_free.md) for zero
# steady-state error without integral action (with integral: 2 instead, 0.147 deg).
# Physical limit 0.1353 deg (aeroelastic limit). Measured: RMSE 0.1358 deg, CE 7.16 deg, mean error over the
# last 1 s -0.0001 deg.
name: u6_tracking_best
plant: {airspeed: 6.0, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 8.0
reference: [{t: 0.0, pitch_deg: 1.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u6_order3.npz
    order: 3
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
