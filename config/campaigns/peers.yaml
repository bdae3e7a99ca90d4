# The closed-loop runs of the report's "Data-driven peers" (aeroelastic report --only peers;
# docs/peers.md) as a campaign: each controller alone, with its tuned values
# (config/tuning/peers_tuned.yaml), on the shipped models and records (config/kernels/peers/).
#   .venv/bin/aeroelastic campaign config/campaigns/peers.yaml --jobs 2 --out runs/peers_campaign
# Written by `python -m aeroelastic_control.report.peers_cli campaign` (test_peers_report.py checks
# it is what that writes); the physical limits are the report's.
name: peers
description: 'Data-driven peers: every identified model flown by the same MPC, DeePC and the Volterra MPC, at 4 airspeeds
  on both plants, regulator and tracking (report section peers).'
scenario: config/scenarios/wagner_mismatch_regulator.yaml
axes:
  plant.aerodynamics: [quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady,
    quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady,
    quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady,
    quasi_steady, quasi_steady, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner,
    wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner,
    wagner, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady,
    quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady,
    quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady, quasi_steady,
    quasi_steady, quasi_steady, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner,
    wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner, wagner,
    wagner]
  plant.airspeed: [6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 12.5, 12.5, 12.5, 12.5, 12.5, 12.5, 12.5, 18.0, 18.0, 18.0, 18.0, 18.0,
    18.0, 18.0, 25.0, 25.0, 25.0, 25.0, 25.0, 25.0, 25.0, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 12.5, 12.5, 12.5, 12.5, 12.5,
    12.5, 12.5, 18.0, 18.0, 18.0, 18.0, 18.0, 18.0, 18.0, 25.0, 25.0, 25.0, 25.0, 25.0, 25.0, 25.0, 6.0, 6.0, 6.0, 6.0, 6.0,
    6.0, 6.0, 12.5, 12.5, 12.5, 12.5, 12.5, 12.5, 12.5, 18.0, 18.0, 18.0, 18.0, 18.0, 18.0, 18.0, 25.0, 25.0, 25.0, 25.0,
    25.0, 25.0, 25.0, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 12.5, 12.5, 12.5, 12.5, 12.5, 12.5, 12.5, 18.0, 18.0, 18.0, 18.0,
    18.0, 18.0, 18.0, 25.0, 25.0, 25.0, 25.0, 25.0, 25.0, 25.0]
  initial_state.pitch_deg: [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0,
    5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0,
    5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  reference.0.pitch_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
    1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
    1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  duration: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0,
    10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0,
    10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 8.0, 8.0, 8.0, 8.0,
    8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0,
    8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 8.0,
    8.0, 8.0, 8.0, 8.0]
  controllers:
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0, w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: &id001 [pitch, plunge]
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u6_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_sindy.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0,
      w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_narx.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u12.5_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_sindy.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0,
      w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u18_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_sindy.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0,
      w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u25_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u6_subspace.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u6_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u6_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u6_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0, w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u6_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u6_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0, w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u12.5_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u18_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u18_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u18_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u18_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0, w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u18_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u18_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u25_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u25_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u25_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u25_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 7.9915856421672355, first_node: free, terminal_cost: 7.805291762864554, time_limit: 1.0, w_plunge: 46.147936225293186}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u25_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u25_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u6_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u6_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_sindy.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u12.5_narx.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u12.5_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_sindy.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u18_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u18_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule, order: 1, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_sindy.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/quasi_steady_u25_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/quasi_steady_u25_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u6_subspace.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u6_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u6_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u6_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u6_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u6_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u12.5_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u12.5_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u18_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u18_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u18_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u18_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u18_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u18_record.npz
  - volterra: {type: volterra_mpc, kernels: config/kernels/schedule_wagner, order: 1, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - subspace: {type: peer_mpc, model: config/kernels/peers/wagner_u25_subspace.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_poly2: {type: peer_mpc, model: config/kernels/peers/wagner_u25_koopman_poly2.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - koopman_rbf20: {type: peer_mpc, model: config/kernels/peers/wagner_u25_koopman_rbf20.npz, horizon: 0.48, control_horizon: 0.01,
      node_spacing: 0.03, w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - sindy: {type: peer_mpc, model: config/kernels/peers/wagner_u25_sindy.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - narx: {type: peer_mpc, model: config/kernels/peers/wagner_u25_narx.npz, horizon: 0.48, control_horizon: 0.01, node_spacing: 0.03,
      w_pitch: 100, w_flap: 0.0, first_node: free, terminal_cost: 1.0, time_limit: 1.0, w_plunge: 0.0}
  - deepc:
      type: deepc
      outputs: *id001
      t_ini: 6
      horizon: 0.3
      w_pitch: 100
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      projection: false
      time_limit: 1.0
      data: config/kernels/peers/wagner_u25_record.npz
  active: [volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20,
    sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2,
    koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace,
    koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc,
    volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20,
    sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2,
    koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace,
    koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc,
    volterra, subspace, koopman_poly2, koopman_rbf20, sindy, narx, deepc, volterra, subspace, koopman_poly2, koopman_rbf20,
    sindy, narx, deepc]
combine: zip
metrics: [pitch_rmse_deg, control_effort_deg, peak_pitch_deg, suppressed, diverged_at_s, solve_time_ms.median, solve_time_ms.p99]
plots:
- {y: pitch_rmse_deg, x: plant.airspeed, lines: active}
