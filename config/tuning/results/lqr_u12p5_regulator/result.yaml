# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/lqr_u12p5_regulator.yaml
space_sha256: e149fd91041e7bd2219bccd618daca9fb2d5e8a842931d38731c32f044ee2bd6
scenarios:
  config/scenarios/u12p5_regulator_thesis.yaml: c407d9198bf7051ced5f94d3bf9c3d180283d2e49f71d14cf3143bc3af0f1a41
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 198
  diverged: 2
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.529
best:
  trial: 173
  value: 1.0021874871284082
  params:
    controllers.lqr.qmax.plunge: 0.2054523770708185
    controllers.lqr.qmax.pitch_deg: 0.37725410585078545
    controllers.lqr.qmax.plunge_rate: 4.97527100343471
    controllers.lqr.qmax.pitch_rate_deg_s: 6.619453628918957
    controllers.lqr.r_pitch_deg: 7.843187982652875
    controllers.lqr.tracking: feedforward
  metrics:
    pitch_rmse_deg: 0.530157180690928
    control_effort_deg: 1.8535216226702798
    peak_pitch_deg: 5.022136473380931
    suppressed: true
best_yaml_sha256: ccf243ddc5bd1bd7f7451164bed92faf56ae5f68197857b458e63690f4242067
command: aeroelastic tune config/scenarios/u12p5_regulator_thesis.yaml --space config/tuning/lqr_u12p5_regulator.yaml
  --trials 200 --seed 0 --out config/tuning/results/lqr_u12p5_regulator
