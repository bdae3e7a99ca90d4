# aeroelastic tune: the study's record (docs/tuning.md, "Shipped results"); the digests say which
# space, scenario and best.yaml it belongs to (aeroelastic report refuses a stale one).
space: config/tuning/lqr_u12p5_tracking.yaml
space_sha256: cc45af6986bc7a73f6f1a7cb0753ca380f3a59dee0603f9496b2482a8faf7ad0
scenarios:
  config/scenarios/u12p5_tracking_thesis.yaml: 0115dba4cff25b157fd7a1ce5e9f11ce948d34c2dc8429653a38c46109bd0920
sampler: tpe
seed: 0
trials: 200
statuses:
  completed: 187
  diverged: 13
objective: 1 x ratio_to_limit
direction: minimize
limits_deg:
  s0: 0.1173
best:
  trial: 194
  value: 1.0020497368751071
  params:
    controllers.lqr.qmax.plunge: 0.6263375564134724
    controllers.lqr.qmax.pitch_deg: 0.11817001725207349
    controllers.lqr.qmax.plunge_rate: 0.5599227240836274
    controllers.lqr.qmax.pitch_rate_deg_s: 4.908461178270635
    controllers.lqr.r_pitch_deg: 19.120396006756906
    controllers.lqr.integral_gain: 1.2986847302402933
  metrics:
    pitch_rmse_deg: 0.11754043413545007
    control_effort_deg: 3.021836012072142
    peak_pitch_deg: 1.0165966536965716
    suppressed: true
best_yaml_sha256: 2e0981955157fb1d4efacf69bb36eadc377c6e887a4dd5ad72260d77d738469a
command: aeroelastic tune config/scenarios/u12p5_tracking_thesis.yaml --space config/tuning/lqr_u12p5_tracking.yaml
  --trials 200 --seed 0 --out config/tuning/results/lqr_u12p5_tracking
