# Written by `python -m aeroelastic_control.report.peers_cli collect` from the studies of
# `... peer_tuning tune` (aeroelastic tune, the space files config/tuning/peers_*.yaml): the
# best values of each controller of the report's "Data-driven peers", by case.
budget:
  trials: 16
  sampler: tpe
  seed: 0
  plant: quasi_steady
  airspeed: 18.0
  objective: ratio_to_limit
cases:
  regulator:
    volterra:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    subspace:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    koopman poly2:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    koopman rbf20:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    sindy:
      w_flap: 7.9915856421672355
      w_plunge: 46.147936225293186
      terminal_cost: 7.805291762864554
    deepc:
      w_flap: 3.58541608762509
      lambda_g: 0.0031731132830500612
      lambda_y: 2165592.339133304
      horizon: 0.3
    narx:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
  tracking:
    volterra:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    subspace:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    koopman poly2:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    koopman rbf20:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    sindy:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    deepc:
      w_flap: 4.513083332904131
      lambda_g: 0.004079369595197961
      lambda_y: 3977703.8352576895
      horizon: 0.3
    narx:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
best:
  regulator:
    volterra:
      ratio_to_limit: 1.003971
      trial: 0
      statuses:
        completed: 16
    subspace:
      ratio_to_limit: 1.003918
      trial: 0
      statuses:
        completed: 16
    koopman poly2:
      ratio_to_limit: 1.007735
      trial: 0
      statuses:
        completed: 16
    koopman rbf20:
      ratio_to_limit: 1.003927
      trial: 0
      statuses:
        completed: 16
    sindy:
      ratio_to_limit: 1.100114
      trial: 8
      statuses:
        diverged: 12
        completed: 4
    deepc:
      ratio_to_limit: 1.084295
      trial: 15
      statuses:
        completed: 16
    narx:
      ratio_to_limit: 1.006779
      trial: 0
      statuses:
        completed: 16
  tracking:
    volterra:
      ratio_to_limit: 1.019666
      trial: 0
      statuses:
        completed: 16
    subspace:
      ratio_to_limit: 1.018646
      trial: 0
      statuses:
        completed: 16
    koopman poly2:
      ratio_to_limit: 1.008619
      trial: 0
      statuses:
        completed: 16
    koopman rbf20:
      ratio_to_limit: 1.017819
      trial: 0
      statuses:
        completed: 16
    sindy:
      ratio_to_limit: 1.073606
      trial: 0
      statuses:
        completed: 16
    deepc:
      ratio_to_limit: 1.306893
      trial: 13
      statuses:
        completed: 16
    narx:
      ratio_to_limit: 1.008618
      trial: 0
      statuses:
        completed: 16
