# aeroelastic tune: the best of 200 trials, trial 136, objective 1.00661
# tuned: controllers.mpc.w_flap=0.003630283749915388, controllers.mpc.horizon=4.0, controllers.mpc.node_spacing=0.05, controllers.mpc.control_horizon=0.1, controllers.mpc.first_node='free', controllers.mpc.order=1, controllers.mpc.offset_free=True
name: u6_tracking_thesis
plant:
  airspeed: 6.0
  nonlinear: true
  params: {}
  dt: 0.01
  flap_limit_deg: 15
  flap_rate_limit_deg_s: null
initial_state:
  plunge: 0.0
  pitch_deg: 0.0
  plunge_rate: 0.0
  pitch_rate_deg_s: 0.0
duration: 8.0
reference:
- t: 0.0
  pitch_deg: 1.0
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u6_order3.npz
    order: 1
    horizon: 4.0
    control_horizon: 0.1
    node_spacing: 0.05
    w_pitch: 100
    w_flap: 0.003630283749915388
    first_node: free
    pad_to: 4.0
    integral: null
    terminal_cost: null
    time_limit: 1.0
    offset_free: true
active: mpc
switches: []
