# Where MPC wins: noisy encoders (pitch and plunge only, 0.05 deg / 0.1 mm) at 18 m/s, above the flutter speed
# Nonlinear plant, from 5 deg pitch, reference 0, 10 s. The controllers on the state estimate take the Kalman
# filter's (docs/estimation.md); every controller of the case is defined, `active` picks the one that flies
# (`--set active=NAME`).
#   mpc       the Volterra MPC of envelope_u18_regulator.yaml on the state estimate
#   mpc_true  the same MPC on the true state
#   lqg       the demo's discrete LQI on the state estimate (LQR + Kalman filter: LQG)
#   lqr       the same LQI on the true state
# Measured (aeroelastic run config/scenarios/wins_sensor_u18.yaml --set active=NAME; all completed), pitch RMSE
# and control effort in deg; the physical limit (exact state, ideal sensor) 0.551 deg:
#   mpc       0.556, CE 4.787     mpc_true  0.553, CE 2.009
#   lqg       0.643, CE 1.940     lqr       0.629, CE 1.796
#   estimated pitch rate RMSE 0.662 deg/s (mpc) to 0.677 deg/s (lqg)
name: wins_sensor_u18
plant: {airspeed: 18, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
sensor: {pitch_noise_deg: 0.05, plunge_noise_m: 1.0e-4, pitch_quantisation_deg: null, delay_steps: 0, seed: 1}
controllers:
  mpc: &mpc
    type: volterra_mpc
    kernels: ../kernels/schedule
    order: 1
    horizon: 0.48
    control_horizon: 0.01
    node_spacing: 0.03
    w_pitch: 100
    w_flap: 0
    first_node: free
    terminal_cost: 1.0
    time_limit: 1.0
    state_source: estimate
  mpc_true:
    <<: *mpc
    state_source: true
  lqg: &lqr
    type: lqr
    design: discrete
    q_method: 1
    qmax: {plunge: 0.01, pitch_deg: 1.0, plunge_rate: 1.0, pitch_rate_deg_s: 10.0}
    r_pitch_deg: 5.0
    tracking: integral
    state_source: estimate
  lqr:
    <<: *lqr
    state_source: true
active: mpc
switches: []
timing: lockstep
