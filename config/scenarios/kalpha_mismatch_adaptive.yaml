# Model mismatch at 12.5 m/s: the plant's linear pitch stiffness k_alpha1 is 20 % below the value the kernels
# were identified at (2.256 instead of 2.82 N m/rad, k_alpha2 = 14.1 kept; linear flutter speed 12.57 m/s instead
# of 12.37), and the MPC of u12p5_regulator_best.yaml with the nominal kernels adapts them online
# (docs/adaptation.md). References: `--set controllers.mpc.kernels=exact --set controllers.mpc.adapt=null` (the
# true plant's own order-1 expansion) and `--set controllers.mpc.adapt=null` (nominal kernels, no adaptation).
name: kalpha_mismatch_adaptive
plant: {airspeed: 12.5, nonlinear: true, params: {k_alpha: [2.256, 14.1]}, dt: 0.01, flap_limit_deg: 15,
        flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers:
  mpc:
    type: volterra_mpc
    kernels: config/kernels/u12p5_order1.npz
    order: 1
    horizon: 4.0
    control_horizon: 0.01
    node_spacing: 0.1
    w_pitch: 100
    w_flap: 0
    first_node: free
    adapt: {forgetting: 0.995, covariance_bound: 1.0, update_every: 25, window_spacing: 0.25}
active: mpc
switches: []
