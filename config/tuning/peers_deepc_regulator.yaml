# DeePC in the report's "Data-driven peers" (regulator): its weight, its two regularisations and its horizon, the same
# budget as every MPC (16 trials, TPE seeded 0; docs/peers.md).
#   .venv/bin/python -m aeroelastic_control.report.peers_cli tune --case regulator --controller deepc
# runs `aeroelastic tune runs/peers_tune/scenarios/regulator_deepc.yaml --space config/tuning/peers_deepc_regulator.yaml
# --trials 16 --seed 0` (scenario: the case at 18 m/s on the quasi-steady plant, DeePC as `peer` on that condition's
# record, its start deepc_u6_regulator.yaml's settings: w_flap 1, lambda_g 1, lambda_y 1e5, horizon 0.5 s).
controller: peer
set: {controllers.peer.time_limit: 1.0}
params:
  controllers.peer.w_flap: {low: 0.0, high: 10.0}
  controllers.peer.lambda_g: {low: 0.001, high: 100.0, log: true}
  controllers.peer.lambda_y: {low: 100.0, high: 1.0e+7, log: true}
  controllers.peer.horizon: {choices: [0.3, 0.5, 0.8]}
objective: ratio_to_limit
constraints: {status: completed}
