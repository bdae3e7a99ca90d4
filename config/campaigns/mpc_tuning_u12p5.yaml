# MPC tuning sweep at the flutter speed (12.5 m/s, regulator, nonlinear plant, 5 deg initial pitch, 10 s):
# horizon x node spacing x flap weight, on the best regulator design's identified kernels.
#   aeroelastic campaign config/campaigns/mpc_tuning_u12p5.yaml --jobs 2 --out runs/mpc_tuning
name: mpc_tuning_u12p5
description: Volterra MPC at 12.5 m/s, horizon x node spacing x w_flap (regulator, 5 deg initial pitch, 10 s).
scenario: config/scenarios/u12p5_regulator_best.yaml
set: {controllers.mpc.time_limit: 1.0}   # a solve budget that never binds: no row depends on the machine's load
axes:
  controllers.mpc.horizon: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]
  controllers.mpc.node_spacing: [0.05, 0.1, 0.25, 0.5]
  controllers.mpc.w_flap: [0, 0.1, 1, 10]
combine: product
metrics: [pitch_rmse_deg, control_effort_deg, peak_pitch_deg, suppressed, solve_time_ms.median, solve_time_ms.max]
plots:
  - {y: pitch_rmse_deg, x: controllers.mpc.horizon, lines: controllers.mpc.w_flap}
  - {type: heatmap, value: pitch_rmse_deg, x: controllers.mpc.horizon, y: controllers.mpc.node_spacing}
  - {y: solve_time_ms.median, x: controllers.mpc.horizon, lines: controllers.mpc.node_spacing}
