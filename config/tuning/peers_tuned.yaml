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
    sindy:
      w_flap: 7.9915856421672355
      w_plunge: 46.147936225293186
      terminal_cost: 7.805291762864554
    narx:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
  tracking:
    sindy:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
    narx:
      w_flap: 0.0
      w_plunge: 0.0
      terminal_cost: 1.0
best:
  regulator:
    sindy:
      ratio_to_limit: 1.100114
      trial: 8
      statuses:
        diverged: 12
        completed: 4
    narx:
      ratio_to_limit: 1.006779
      trial: 0
      statuses:
        completed: 16
  tracking:
    sindy:
      ratio_to_limit: 1.073606
      trial: 0
      statuses:
        completed: 16
    narx:
      ratio_to_limit: 1.008618
      trial: 0
      statuses:
        completed: 16
