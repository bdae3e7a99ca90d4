# Every MPC of the report's "Data-driven peers" (tracking): the Volterra MPC and the MPC flown on each peer model
# (subspace, Koopman, SINDy, ...), one space for all, the same budget (16 trials, TPE seeded 0; docs/peers.md).
#   .venv/bin/python -m aeroelastic_control.report.peers_cli tune --case tracking
# runs `aeroelastic tune runs/peers_tune/scenarios/tracking_NAME.yaml --space config/tuning/peers_mpc_tracking.yaml --trials 16
# --seed 0` for each controller (scenario: the case at 18 m/s on the quasi-steady plant, the controller as `peer`,
# its start the case's MPC: w_flap 0, w_plunge 0, terminal_cost 1). w_pitch stays 100 (only the ratios matter); every
# solve gets 1 s (a budget that never binds: a trial is a pure function of its values).
controller: peer
set: {controllers.peer.time_limit: 1.0}
params:
  controllers.peer.w_flap: {low: 0.0, high: 10.0}
  controllers.peer.w_plunge: {low: 0.0, high: 100.0}
  controllers.peer.terminal_cost: {low: 0.0, high: 10.0}
objective: ratio_to_limit
constraints: {status: completed}
