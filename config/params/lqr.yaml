# ROS parameters of lqr_node: plant it is designed for, and the scenario options of an `lqr` controller
# (nested keys become dotted parameter names: options.qmax.pitch_deg).
lqr_node:
  ros__parameters:
    controller_name: lqr
    airspeed: 12.5
    nonlinear: true
    dt: 0.01
    flap_limit_deg: 15.0
    flap_rate_limit_deg_s: 0.0
    options:
      design: discrete
      q_method: 1
      qmax: {plunge: 0.01, pitch_deg: 1.0, plunge_rate: 1.0, pitch_rate_deg_s: 10.0}
      r_pitch_deg: 5.0
      tracking: integral
