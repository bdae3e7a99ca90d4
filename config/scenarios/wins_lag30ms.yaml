# Where MPC wins: servo lag 30 ms (first-order, tau = 0.03 s) at the flutter speed 12.5 m/s, nonlinear plant, from 5 deg pitch,
# reference 0, 10 s (the demo's plant and controllers, docs/actuator.md). Every controller of the case
# is defined; `active` picks the one that flies (`--set active=NAME`).
#   mpc              Volterra MPC predicting through the servo (actuator_model follows the plant)
#   mpc_no_actuator  the same MPC ignoring the lag and the delay (actuator_model: false)
#   lqr              the demo's discrete LQI
#   lqr_aw           the LQI with the servo in its design (anti_windup: actuator_state)
# Measured (aeroelastic run config/scenarios/wins_lag30ms.yaml --set active=NAME; all completed, none diverged):
#   mpc              RMSE 0.5478 deg, CE 1.479 deg
#   mpc_no_actuator  RMSE 2.1588 deg, CE 11.414 deg
#   lqr              RMSE 0.6185 deg, CE 0.942 deg
#   lqr_aw           RMSE 0.6566 deg, CE 1.091 deg
name: wins_lag30ms
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null,
        flap_lag_s: 0.03, flap_delay_steps: 0}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers:
  mpc: &mpc
    type: volterra_mpc
    kernels: ../kernels/u12p5_order1.npz
    order: 1
    horizon: 2.0
    control_horizon: 0.01
    node_spacing: 0.05
    w_pitch: 100
    w_flap: 0
    first_node: free
    integral: null
    time_limit: 0.5
  mpc_no_actuator:
    <<: *mpc
    actuator_model: false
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
active: mpc
switches: []
timing: lockstep
