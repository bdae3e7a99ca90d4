# The demo (`make demo`): flutter speed 12.5 m/s, nonlinear plant (open loop: a 2 Hz limit cycle),
# starting from 5 deg pitch with one constant 1 deg pitch reference. The Volterra MPC (identified
# linear kernels, re-solved every step, integral action) is active first; half-way the flap mux
# switches to the LQR (discrete, LQI tracking), which has been running in hot standby.
name: demo_switch
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 1.0}]
controllers:
  volterra_mpc:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 2.0
    control_horizon: 0.01
    node_spacing: 0.05
    w_pitch: 100
    w_flap: 0
    first_node: free
    integral: 2.0
    # A lockstep run waits for every answer, so a solve may take its time: with no wall-clock
    # cut-off the ROS run is the in-process run to the last bit (realtime runs use 0.8 dt).
    time_limit: 0.5
  lqr:
    type: lqr
    design: discrete
    q_method: 1
    qmax: {plunge: 0.01, pitch_deg: 1.0, plunge_rate: 1.0, pitch_rate_deg_s: 10.0}
    r_pitch_deg: 5.0
    tracking: integral
active: volterra_mpc
switches: [{t: 5.0, controller: lqr}]
fallback: lqr
timing: lockstep
