# Every data-driven peer in one run (issue 30, docs/peers.md): the MPC flown on the subspace, Koopman, SINDy and NARX
# models, DeePC, and the Volterra MPC, all computing every step (hot standby); the mux hands the flap to each in turn,
# a second each, and to the Volterra MPC at 5 s. Nonlinear plant at 6 m/s, from a 5 deg pitch, then pitch steps, so
# that each one has something to do while it is in charge.
# The model files: aeroelastic identify --model subspace --airspeed 6 --out config/kernels/u6_subspace.npz;
# --model sindy --degree 2 --out config/kernels/u6_sindy2.npz; --model narx --degree 2 --out config/kernels/u6_narx2.npz
# (10 s of band-limited random flap, peak 5 deg, simulated on the nonlinear plant from rest); u6_koopman2.npz as
# koopman_u6_regulator.yaml says. The peers fly a 1 s horizon (nodes every 0.05 s), re-solved every step.
# aeroelastic run config/scenarios/peers_u6_switch.yaml --ros: each in its own process, as the demo's layout.
name: peers_u6_switch
plant: {airspeed: 6.0, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 6.0
reference:
  - {t: 0.0, pitch_deg: 0.0}
  - {t: 1.5, pitch_deg: 1.0}
  - {t: 3.5, pitch_deg: -1.0}
  - {t: 5.5, pitch_deg: 0.0}
controllers:
  subspace:
    {type: peer_mpc, model: ../kernels/u6_subspace.npz, model_type: subspace, horizon: 1.0, control_horizon: 0.01,
     node_spacing: 0.05, w_pitch: 100, w_flap: 0.1, first_node: free}
  koopman:
    {type: peer_mpc, model: ../kernels/u6_koopman2.npz, model_type: koopman, horizon: 1.0, control_horizon: 0.01,
     node_spacing: 0.05, w_pitch: 100, w_flap: 0.1, first_node: free}
  sindy:
    {type: peer_mpc, model: ../kernels/u6_sindy2.npz, model_type: sindy, horizon: 1.0, control_horizon: 0.01,
     node_spacing: 0.05, w_pitch: 100, w_flap: 0.1, first_node: free}
  narx:
    {type: peer_mpc, model: ../kernels/u6_narx2.npz, model_type: narx, horizon: 1.0, control_horizon: 0.01,
     node_spacing: 0.05, w_pitch: 100, w_flap: 0.1, first_node: free}
  deepc:
    type: deepc
    data: simulate
    excitation: {amplitude_deg: 5.0, duration: 10.0, bandwidth_hz: 5.0, seed: 0}
    outputs: [pitch, plunge]
    t_ini: 6
    horizon: 0.5
    w_pitch: 100
    w_flap: 1
    lambda_g: 1.0
    lambda_y: 1.0e+5
    time_limit: 0.5  # DeePC keeps its time limit in process too (8 ms by default: on a loaded machine, fallbacks)
  mpc:
    {type: volterra_mpc, kernels: ../kernels/u6_order1.npz, order: 1, horizon: 4.0, control_horizon: 0.01,
     node_spacing: 0.1, w_pitch: 100, w_flap: 0, first_node: free}
active: subspace
switches:
  - {t: 1.0, controller: koopman}
  - {t: 2.0, controller: sindy}
  - {t: 3.0, controller: narx}
  - {t: 4.0, controller: deepc}
  - {t: 5.0, controller: mpc}
