# Open loop at 6 m/s, nonlinear plant (stable).
# docs/plant.md: pitch RMSE 0.609 deg (thesis Table 5.9: 0.588, the unexplained 3 % gap).
name: u6_open_loop
plant: {airspeed: 6.0, nonlinear: true, params: {}, dt: 0.01, flap_limit_deg: 15, flap_rate_limit_deg_s: null}
initial_state: {plunge: 0.0, pitch_deg: 5.0, plunge_rate: 0.0, pitch_rate_deg_s: 0.0}
duration: 10.0
reference: [{t: 0.0, pitch_deg: 0.0}]
controllers: {}
active: null
switches: []
