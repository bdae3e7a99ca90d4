# Monte Carlo robustness study: 200 Dryden turbulence seeds x 3 airspeeds x 3 controllers (the Volterra MPC,
# the MPC with gust preview, the demo's LQI; config/scenarios/wins_dryden_u12p5.yaml), the pitch stiffness
# k_alpha1 drawn uniformly within +-20 % of 2.82 N m/rad (one draw per seed, zipped with it: seed i always
# flies the same wing). 1,800 runs of 20 s each (the scenario's 60 s shortened to keep the study an afternoon's
# work on a laptop; drop `set.duration` for the full length). The MPC's kernels are the 12.5 m/s ones at every
# airspeed and stiffness (the model mismatch is part of the study).
#   aeroelastic campaign config/campaigns/monte_carlo_dryden.yaml --jobs 2 --out runs/monte_carlo
#   aeroelastic campaign config/campaigns/monte_carlo_dryden.yaml --scheduler tcp://HOST:8786 --out runs/monte_carlo
name: monte_carlo_dryden
description: Dryden turbulence (sigma 0.5 m/s, L 10 m) seeds x airspeeds x controllers, k_alpha1 +-20 %.
scenario: config/scenarios/wins_dryden_u12p5.yaml
set: {duration: 20.0}
axes:
  disturbance.seed: {range: [1, 200, 1]}
  plant.params.k_alpha1: {uniform: [2.256, 3.384], draws: 200, seed: 16}
  plant.airspeed: [11.0, 12.5, 14.0]
  active: [volterra_mpc, volterra_mpc_preview, lqr]
combine: [[disturbance.seed, plant.params.k_alpha1], [plant.airspeed], [active]]
metrics: [pitch_rmse_deg, control_effort_deg, peak_pitch_deg, solve_time_ms.median]
plots:
  - {y: pitch_rmse_deg, x: plant.airspeed, lines: active}
  - {y: peak_pitch_deg, x: plant.airspeed, lines: active}
