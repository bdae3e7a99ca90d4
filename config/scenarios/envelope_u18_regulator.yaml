# The flight envelope at 18 m/s, above the flutter speed (12.37 m/s; the open loop diverges): nonlinear plant,
# 5 deg initial pitch, reference 0, flap limit 15 deg. The Volterra MPC of `aeroelastic envelope` on the shipped
# kernel schedule (config/kernels/schedule: order-1 kernels identified in closed loop; the 18 m/s entry's horizon
# 0.48 s and node spacing 0.03 s), re-solved every step, free first node, w_alpha 100, w_beta 0, Riccati terminal
# cost; offline solve budget 1 s (never reached: median solve 0.25 ms).
# Physical limit 0.551 deg. Measured: RMSE 0.553 deg at CE 2.01 deg (1.00 x the limit; the demo's LQI: 0.629).
name: envelope_u18_regulator
plant: {airspeed: 18, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/schedule
    order: 1
    horizon: 0.48
    control_horizon: 0.01
    node_spacing: 0.03
    w_pitch: 100
    w_flap: 0
    first_node: free
    terminal_cost: 1.0
    time_limit: 1.0
active: mpc
switches: []
