# aeroelastic tune: the best of 200 trials, trial 173, objective 1.00219
# tuned: controllers.lqr.qmax.plunge=0.2054523770708185, controllers.lqr.qmax.pitch_deg=0.37725410585078545, controllers.lqr.qmax.plunge_rate=4.97527100343471, controllers.lqr.qmax.pitch_rate_deg_s=6.619453628918957, controllers.lqr.r_pitch_deg=7.843187982652875, controllers.lqr.tracking='feedforward'
name: u12p5_regulator_thesis
plant:
  airspeed: 12.5
  nonlinear: true
  params: {}
  dt: 0.01
  flap_limit_deg: 15
  flap_rate_limit_deg_s: null
initial_state:
  plunge: 0.0
  pitch_deg: 5.0
  plunge_rate: 0.0
  pitch_rate_deg_s: 0.0
duration: 10.0
reference:
- t: 0.0
  pitch_deg: 0.0
controllers:
  lqr:
    type: lqr
    design: discrete
    q_method: 1
    r_pitch_deg: 7.843187982652875
    tracking: feedforward
    qmax:
      plunge: 0.2054523770708185
      pitch_deg: 0.37725410585078545
      plunge_rate: 4.97527100343471
      pitch_rate_deg_s: 6.619453628918957
active: lqr
switches: []
