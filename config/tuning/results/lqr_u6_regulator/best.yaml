# aeroelastic tune: the best of 200 trials, trial 170, objective 1.00065
# tuned: controllers.lqr.qmax.plunge=0.058546720894091325, controllers.lqr.qmax.pitch_deg=0.5530222597281433, controllers.lqr.qmax.plunge_rate=0.12931726752565617, controllers.lqr.qmax.pitch_rate_deg_s=6.692077683091641, controllers.lqr.r_pitch_deg=72.93692307282066, controllers.lqr.tracking='feedforward'
name: u6_regulator_thesis
plant:
  airspeed: 6.0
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
    r_pitch_deg: 72.93692307282066
    tracking: feedforward
    qmax:
      plunge: 0.058546720894091325
      pitch_deg: 0.5530222597281433
      plunge_rate: 0.12931726752565617
      pitch_rate_deg_s: 6.692077683091641
active: lqr
switches: []
