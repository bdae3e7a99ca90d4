# The rate-limit kernel schedule, written by scripts/make_rate_schedule.py (do not edit by hand):
# order-2 kernels identified in closed loop under the demo's LQI with a 3 deg, 5 Hz excitation (seeds 0/10000); memory = the entry's horizon. Format: docs/kernel_schedule.md.
format: aeroelastic_control.kernel_schedule
format_version: 1
entries:
  - {airspeed: 24, file: u24_order2.npz, order: 2, horizon: 0.48, node_spacing: 0.08}
  - {airspeed: 25, file: u25_order2.npz, order: 2, horizon: 0.48, node_spacing: 0.08}
  - {airspeed: 26, file: u26_order2.npz, order: 2, horizon: 0.48, node_spacing: 0.08}
  - {airspeed: 27, file: u27_order2.npz, order: 2, horizon: 0.48, node_spacing: 0.08}
  - {airspeed: 28, file: u28_order2.npz, order: 2, horizon: 0.48, node_spacing: 0.08}
  - {airspeed: 29, file: u29_order2.npz, order: 2, horizon: 0.48, node_spacing: 0.08}
  - {airspeed: 30, file: u30_order2.npz, order: 2, horizon: 0.48, node_spacing: 0.08}
