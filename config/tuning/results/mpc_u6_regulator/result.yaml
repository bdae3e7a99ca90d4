# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/mpc_u6_regulator.yaml
space_sha256: 3b2a22aa20fac085321b601bc7a230249998c2d79690c426433d85b63915074a
scenarios:
  config/scenarios/u6_regulator_thesis.yaml: ef085a6147b67e59a91b3105da6ca8fc6c2d920d1b0c84ffa24a441c813c025e
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 192
  failed: 8
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.526
best:
  trial: 74
  value: 1.0010013412351035
  params:
    controllers.mpc.w_flap: 0.018210029647157566
    controllers.mpc.horizon: 2.0
    controllers.mpc.node_spacing: 0.05
    controllers.mpc.control_horizon: 0.01
    controllers.mpc.first_node: free
    controllers.mpc.order: 3
  metrics:
    pitch_rmse_deg: 0.5265267054896645
    control_effort_deg: 2.2564201593583064
    peak_pitch_deg: 5.0
    suppressed: true
best_yaml_sha256: 584b21d42172434742340b30b2b2ef710709fa8852e38292db04835e713c4df3
command: aeroelastic tune config/scenarios/u6_regulator_thesis.yaml --space config/tuning/mpc_u6_regulator.yaml
  --trials 200 --seed 0 --out config/tuning/results/mpc_u6_regulator
