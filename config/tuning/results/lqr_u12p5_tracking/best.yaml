# aeroelastic tune: the best of 200 trials, trial 194, objective 1.00205
# tuned: controllers.lqr.qmax.plunge=0.6263375564134724, controllers.lqr.qmax.pitch_deg=0.11817001725207349, controllers.lqr.qmax.plunge_rate=0.5599227240836274, controllers.lqr.qmax.pitch_rate_deg_s=4.908461178270635, controllers.lqr.r_pitch_deg=19.120396006756906, controllers.lqr.integral_gain=1.2986847302402933
name: u12p5_tracking_thesis
plant:
  airspeed: 12.5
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
    r_pitch_deg: 19.120396006756906
    tracking: integral
    integral_gain: 1.2986847302402933
    qmax:
      plunge: 0.6263375564134724
      pitch_deg: 0.11817001725207349
      plunge_rate: 0.5599227240836274
      pitch_rate_deg_s: 4.908461178270635
active: lqr
switches: []
