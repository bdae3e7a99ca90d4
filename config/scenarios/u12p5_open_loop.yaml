# Open loop at the linear flutter speed, nonlinear plant: limit cycle (~2 Hz).
# docs/plant.md: pitch RMSE 3.272 deg (thesis Table 5.20: 3.272).
name: u12p5_open_loop
plant: {airspeed: 12.5, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers: {}
active: null
switches: []
