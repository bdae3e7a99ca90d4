# ROS parameters of volterra_mpc_node: the plant it is designed for, and the scenario options of a
# `volterra_mpc` controller (nested keys become dotted parameter names: options.horizon, ...).
volterra_mpc_node:
  ros__parameters:
    controller_name: volterra_mpc
    airspeed: 12.5
    nonlinear: true
    dt: 0.01
    flap_limit_deg: 15.0
    flap_rate_limit_deg_s: 0.0
    options:
      kernels: config/kernels/u12p5_order1.npz
      order: 1
      horizon: 2.0
      control_horizon: 0.01
      node_spacing: 0.05
      w_pitch: 100.0
      w_flap: 0.0
      first_node: free
      integral: 2.0
