# aeroelastic tune: the best of 200 trials, trial 186, objective 1.00076
# tuned: controllers.mpc.w_flap=0.002898173651859921, controllers.mpc.horizon=0.6, controllers.mpc.node_spacing=0.01, controllers.mpc.control_horizon=0.01, controllers.mpc.first_node='free', controllers.mpc.offset_free=True
name: u12p5_tracking_thesis
plant:
  airspeed: 12.5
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
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 0.6
    control_horizon: 0.01
    node_spacing: 0.01
    w_pitch: 100
    w_flap: 0.002898173651859921
    first_node: free
    pad_to: null
    integral: null
    terminal_cost: null
    time_limit: 1.0
    offset_free: true
active: mpc
switches: []
