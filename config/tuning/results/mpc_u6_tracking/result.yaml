# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/mpc_u6_tracking.yaml
space_sha256: 0e6bdf730c64034c95f4b124c8a580a58f9f49fda1540c517d1583d28b3522ec
scenarios:
  config/scenarios/u6_tracking_thesis.yaml: ca0592c10793d4a75da9e8cc9f4826714cc65da5b9cee9b96ab5440242fa6516
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 196
  failed: 4
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.1353
best:
  trial: 136
  value: 1.006609029632742
  params:
    controllers.mpc.w_flap: 0.003630283749915388
    controllers.mpc.horizon: 4.0
    controllers.mpc.node_spacing: 0.05
    controllers.mpc.control_horizon: 0.1
    controllers.mpc.first_node: free
    controllers.mpc.order: 1
    controllers.mpc.offset_free: true
  metrics:
    pitch_rmse_deg: 0.13619420170931
    control_effort_deg: 7.095546291284614
    peak_pitch_deg: 1.0122427548738235
    suppressed: true
best_yaml_sha256: 6ac63d4d418c151a8302fa3414285f0fb18a71dcb22d7af45765dcf4edf56fd3
command: aeroelastic tune config/scenarios/u6_tracking_thesis.yaml --space config/tuning/mpc_u6_tracking.yaml
  --trials 200 --seed 0 --out config/tuning/results/mpc_u6_tracking
