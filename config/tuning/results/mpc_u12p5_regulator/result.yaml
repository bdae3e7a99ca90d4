# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/mpc_u12p5_regulator.yaml
space_sha256: a78aba87d2cfbae69797bec5f8cee5fd7c98e4d1ce2d2fd47ff3dffb2303bd11
scenarios:
  config/scenarios/u12p5_regulator_thesis.yaml: c407d9198bf7051ced5f94d3bf9c3d180283d2e49f71d14cf3143bc3af0f1a41
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 181
  failed: 19
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.529
best:
  trial: 165
  value: 1.0042259358684529
  params:
    controllers.mpc.w_flap: 0.0019510953656713126
    controllers.mpc.horizon: 1.0
    controllers.mpc.node_spacing: 0.05
    controllers.mpc.control_horizon: 0.01
    controllers.mpc.first_node: free
  metrics:
    pitch_rmse_deg: 0.5312355200744115
    control_effort_deg: 1.8892588385996336
    peak_pitch_deg: 5.02084047609876
    suppressed: true
best_yaml_sha256: 1731582c5668140056b681a516fc61282ad258767d6ad0902c4488628237e96d
command: aeroelastic tune config/scenarios/u12p5_regulator_thesis.yaml --space config/tuning/mpc_u12p5_regulator.yaml
  --trials 200 --seed 0 --out config/tuning/results/mpc_u12p5_regulator
