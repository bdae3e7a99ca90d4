# Where MPC wins: flap limit 3 deg at the flutter speed 12.5 m/s, nonlinear plant, from 5 deg pitch, reference 0, 10 s
# (the demo's plant and controllers, the table of docs/where_mpc_wins.md: demo_switch.yaml --set switches=[]
# --set reference.0.pitch_deg=0 --set controllers.volterra_mpc.integral=null --set plant.flap_limit_deg=3).
# Every controller of the case is defined; `active` picks the one that flies (`--set active=NAME`):
#   volterra_mpc  the demo's Volterra MPC (identified linear kernels, re-solved every step), no integral action
#   lqr           the demo's discrete LQI
#   lqr_aw        the LQI with the servo in its design (anti_windup: actuator_state, docs/actuator.md)
# Measured, deg (aeroelastic run config/scenarios/wins_flap3.yaml --set active=NAME; aeroelastic limit FILE):
#   volterra_mpc RMSE 0.624 (CE 0.657), 1.005 x the limit; lqr 0.736 (CE 0.869); lqr_aw 0.717 (CE 0.763); physical limit 0.622 (0.6215).
name: wins_flap3
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 3, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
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
    integral: null
    time_limit: 0.5
  lqr: &lqr
    type: lqr
    design: discrete
    q_method: 1
    qmax: {plunge: 0.01, pitch_deg: 1.0, plunge_rate: 1.0, pitch_rate_deg_s: 10.0}
    r_pitch_deg: 5.0
    tracking: integral
  lqr_aw:
    <<: *lqr
    anti_windup: actuator_state
active: volterra_mpc
switches: []
fallback: lqr
timing: lockstep
