# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/lqr_u6_tracking.yaml
space_sha256: f45ddd0427562d8928ff6093aaee889498c25647b8829b7d631c7f63fa8cd631
scenarios:
  config/scenarios/u6_tracking_thesis.yaml: ca0592c10793d4a75da9e8cc9f4826714cc65da5b9cee9b96ab5440242fa6516
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 200
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.1353
best:
  trial: 166
  value: 1.0009467229906497
  params:
    controllers.lqr.qmax.plunge: 0.38924152417606384
    controllers.lqr.qmax.pitch_deg: 0.11060028191764791
    controllers.lqr.qmax.plunge_rate: 0.7605056681225482
    controllers.lqr.qmax.pitch_rate_deg_s: 12.810644151152676
    controllers.lqr.r_pitch_deg: 18.53528318008466
    controllers.lqr.integral_gain: 1.0165275022305238
  metrics:
    pitch_rmse_deg: 0.1354280916206349
    control_effort_deg: 7.3235223770669
    peak_pitch_deg: 1.0558752843531212
    suppressed: true
best_yaml_sha256: 4b4f0df1196d64edf84b0edc1051bc614f94da6690e3fa2ed828a253941da3a8
command: aeroelastic tune config/scenarios/u6_tracking_thesis.yaml --space config/tuning/lqr_u6_tracking.yaml
  --trials 200 --seed 0 --out config/tuning/results/lqr_u6_tracking
