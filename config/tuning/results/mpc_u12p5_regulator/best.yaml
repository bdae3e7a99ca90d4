# aeroelastic tune: the best of 200 trials, trial 165, objective 1.00423
# tuned: controllers.mpc.w_flap=0.0019510953656713126, controllers.mpc.horizon=1.0, controllers.mpc.node_spacing=0.05, controllers.mpc.control_horizon=0.01, controllers.mpc.first_node='free'
name: u12p5_regulator_thesis
plant:
  airspeed: 12.5
  nonlinear: true
  params: {}
  dt: 0.01
  flap_limit_deg: 15
  flap_rate_limit_deg_s: null
initial_state:
  plunge: 0.0
  pitch_deg: 5.0
  plunge_rate: 0.0
  pitch_rate_deg_s: 0.0
duration: 10.0
reference:
- t: 0.0
  pitch_deg: 0.0
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 1.0
    control_horizon: 0.01
    node_spacing: 0.05
    w_pitch: 90
    w_flap: 0.0019510953656713126
    first_node: free
    pad_to: null
    integral: null
    terminal_cost: null
    time_limit: 1.0
active: mpc
switches: []
