# Our best regulator design at 12.5 m/s: identified linear model (4 s window), re-solved every step,
# free first node, dT_D 0.1 s, w_alpha 100, w_beta 0.
# Physical limit 0.529 deg. Measured: RMSE 0.543 deg at CE 1.18 deg (thesis: 0.407 unreproducible, 0.595 ours).
name: u12p5_regulator_best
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
