# Airspeed ramp 10 -> 25 m/s over 60 s, through the flutter speed (12.37 m/s), tracking 1 deg: the Volterra MPC
# has only the kernels identified at 10 m/s (config/kernels/u10_order1.npz, `aeroelastic identify --airspeed 10
# --order 1`) and adapts them online (docs/adaptation.md); no schedule. Without adaptation
# (`--set controllers.mpc.adapt=null`) the same MPC stays bounded but its pitch drifts from the reference as the
# kernels go out of date (see docs/adaptation.md for the measured figures).
name: airspeed_ramp_adaptive
plant: {airspeed: [{t: 0, U: 10}, {t: 60, U: 25}], nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15,
        flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 0.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 60.0
reference: [{t: 0.0, pitch_deg: 1.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u10_order1.npz
    order: 1
    horizon: 1.0
    control_horizon: 0.01
    node_spacing: 0.1
    w_pitch: 100
    w_flap: 0
    first_node: free
    adapt: {forgetting: 0.995, covariance_bound: 1.0, update_every: 25, window_spacing: 0.1}
active: mpc
switches: []
