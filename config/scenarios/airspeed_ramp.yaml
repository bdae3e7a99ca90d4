# An airspeed ramp through the flutter speed (12.37 m/s): 10 to 25 m/s over 60 s, then 5 s at 25 m/s,
# nonlinear plant from 5 deg pitch with a constant 1 deg pitch reference. The simulator takes step k at
# the profile's airspeed at t_k (piecewise linear, constant after the last point) and publishes it on
# /aeroelastic/airspeed; every controller follows it (set_airspeed before it answers the state of step k):
# the Volterra MPC (on the shipped kernel schedule) interpolates its kernels between the entries around the
# airspeed, the LQR (the demo's discrete LQI, in hot standby and the fallback) its gain between designs 0.1 m/s
# apart. What it must do (docs/envelope.md): the loop never diverges and
# |pitch - reference| <= 0.5 deg after the first 2 s; the bag of its --ros run analyses per segment.
# Measured (in process and --ros, equal to 1e-9; `aeroelastic analyze` on the bag gives the same): completed,
# pitch RMSE 0.1706 deg, |pitch - reference| <= 0.017 deg after the first 2 s, the flap at its 15 deg limit only
# in the first 0.16 s (from 5 deg) and within 3 deg after 1 s, MPC median solve 0.3 ms, airspeed_m_s {start: 10,
# end: 25}.
name: airspeed_ramp
plant:
  airspeed: [{t: 0.0, U: 10.0}, {t: 60.0, U: 25.0}]
  nonlinear: true
  params: {}
  dt: 0.01
  flap_limit_deg: 15
  flap_rate_limit_deg_s: null
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 65.0
reference: [{t: 0.0, pitch_deg: 1.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/schedule   # order-1 kernels 6-40 m/s, identified in closed loop, interpolated in U
    order: 1
    horizon: 0.48                      # the entries' own horizon and node spacing
    control_horizon: 0.01
    node_spacing: 0.03
    w_pitch: 100
    w_flap: 0
    first_node: free
    integral: 2.0
    terminal_cost: 1.0
    # A lockstep run waits for every answer: no wall-clock cut-off, so the ROS run is the in-process run.
    time_limit: 0.5
  lqr:
    type: lqr
    design: discrete
    q_method: 1
    qmax: {plunge: 0.01, pitch_deg: 1.0, plunge_rate: 1.0, pitch_rate_deg_s: 10.0}
    r_pitch_deg: 5.0
    tracking: integral
active: mpc
fallback: lqr
switches: []
timing: lockstep
