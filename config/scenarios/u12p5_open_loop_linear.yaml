# Open loop at the linear flutter speed, linear plant: diverges (time to double ~8 s).
# docs/plant.md: pitch RMSE 4.418 deg (thesis Table 4.20: 4.421).
name: u12p5_open_loop_linear
plant: {airspeed: 12.5, nonlinear: false, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers: {}
active: null
switches: []
