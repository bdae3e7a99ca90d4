# ROS parameters of the flap mux. Switch at runtime with
#   ros2 param set /flap_mux active_controller lqr      (or: aeroelastic switch lqr)
flap_mux:
  ros__parameters:
    controllers: [volterra_mpc, lqr]
    active_controller: volterra_mpc
    fallback_controller: lqr
    watchdog_steps: 3
    watchdog_timeout_s: 0.25
