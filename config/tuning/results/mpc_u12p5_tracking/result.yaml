# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/mpc_u12p5_tracking.yaml
space_sha256: 58c1189b91931b5abc35c3c056d968345f5d1bfd38dc1ebdbd8db805bf49cad7
scenarios:
  config/scenarios/u12p5_tracking_thesis.yaml: 0115dba4cff25b157fd7a1ce5e9f11ce948d34c2dc8429653a38c46109bd0920
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 168
  failed: 32
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.1173
best:
  trial: 186
  value: 1.0007589827808552
  params:
    controllers.mpc.w_flap: 0.002898173651859921
    controllers.mpc.horizon: 0.6
    controllers.mpc.node_spacing: 0.01
    controllers.mpc.control_horizon: 0.01
    controllers.mpc.first_node: free
    controllers.mpc.offset_free: true
  metrics:
    pitch_rmse_deg: 0.11738902868019431
    control_effort_deg: 3.0097740755425697
    peak_pitch_deg: 0.9994513201332352
    suppressed: true
best_yaml_sha256: 9eefeb67b96103752ecae8a1aaa8bf2b4561dc7b6602540a5ed4057993165b5e
command: aeroelastic tune config/scenarios/u12p5_tracking_thesis.yaml --space config/tuning/mpc_u12p5_tracking.yaml
  --trials 200 --seed 0 --out config/tuning/results/mpc_u12p5_tracking
