# ROS parameters of sim_node (ros2 run aeroelastic_control sim_node --ros-args --params-file config/params/sim_node.yaml)
sim_node:
  ros__parameters:
    airspeed: 12.5              # m/s, may be changed at runtime
    nonlinear: true
    initial_pitch_deg: 5.0
    dt: 0.01                    # s
    flap_limit_deg: 15.0
    flap_rate_limit_deg_s: 0.0  # <= 0: no rate limit
    timing: realtime            # lockstep | realtime
    lockstep_timeout_s: 1.0
    duration_s: 0.0             # 0: run until stopped
