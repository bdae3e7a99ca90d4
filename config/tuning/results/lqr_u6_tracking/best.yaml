# aeroelastic tune: the best of 200 trials, trial 166, objective 1.00095
# tuned: controllers.lqr.qmax.plunge=0.38924152417606384, controllers.lqr.qmax.pitch_deg=0.11060028191764791, controllers.lqr.qmax.plunge_rate=0.7605056681225482, controllers.lqr.qmax.pitch_rate_deg_s=12.810644151152676, controllers.lqr.r_pitch_deg=18.53528318008466, controllers.lqr.integral_gain=1.0165275022305238
name: u6_tracking_thesis
plant:
  airspeed: 6.0
  nonlinear: true
  params: {}
  dt: 0.01
  flap_limit_deg: 15
  flap_rate_limit_deg_s: null
initial_state:
  plunge: 0.0
  pitch_deg: 0.0
  plunge_rate: 0.0
  pitch_rate_deg_s: 0.0
duration: 8.0
reference:
- t: 0.0
  pitch_deg: 1.0
controllers:
  lqr:
    type: lqr
    design: discrete
    q_method: 1
    r_pitch_deg: 18.53528318008466
    tracking: integral
    integral_gain: 1.0165275022305238
    qmax:
      plunge: 0.38924152417606384
      pitch_deg: 0.11060028191764791
      plunge_rate: 0.7605056681225482
      pitch_rate_deg_s: 12.810644151152676
active: lqr
switches: []
