# Our best regulator design at 6 m/s: identified linear model (V0 + V1), re-solved every step (T_C = dt),
# free first node, dT_D 0.1 s. The third-order model gives the same RMSE here at five times the solve time.
# Physical limit 0.526 deg. Measured: RMSE 0.528 deg, CE 1.95 deg, about 0.2 ms per solve.
name: u6_regulator_best
plant: {airspeed: 6.0, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u6_order1.npz
    order: 1
    horizon: 4.0
    control_horizon: 0.01
    node_spacing: 0.1
    w_pitch: 100
    w_flap: 0
    first_node: free
    pad_to: null
    integral: null
    terminal_cost: null
active: mpc
switches: []
