# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/lqr_u6_regulator.yaml
space_sha256: 5565d4e5c7ce3398fb122a3acba1c53ee71f488b0e551474091c8176896e2651
scenarios:
  config/scenarios/u6_regulator_thesis.yaml: ef085a6147b67e59a91b3105da6ca8fc6c2d920d1b0c84ffa24a441c813c025e
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 200
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.526
best:
  trial: 170
  value: 1.000646729345642
  params:
    controllers.lqr.qmax.plunge: 0.058546720894091325
    controllers.lqr.qmax.pitch_deg: 0.5530222597281433
    controllers.lqr.qmax.plunge_rate: 0.12931726752565617
    controllers.lqr.qmax.pitch_rate_deg_s: 6.692077683091641
    controllers.lqr.r_pitch_deg: 72.93692307282066
    controllers.lqr.tracking: feedforward
  metrics:
    pitch_rmse_deg: 0.5263401796358077
    control_effort_deg: 2.611193597387577
    peak_pitch_deg: 5.0
    suppressed: true
best_yaml_sha256: 40978cf95482388b4562c23a610ba4bf72080893d8d9c8d6c0459bb4e1e8dc44
command: aeroelastic tune config/scenarios/u6_regulator_thesis.yaml --space config/tuning/lqr_u6_regulator.yaml
  --trials 200 --seed 0 --out config/tuning/results/lqr_u6_regulator
