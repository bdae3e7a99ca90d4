# ROS parameters of recorder_node. `output` must not exist (a bag is never overwritten); leave it
# unset to get rosbag2_<date>-<time> in the working directory.
recorder_node:
  ros__parameters:
    expected_controllers: [volterra_mpc, lqr]
    chunk_size: 65536        # bytes
    chunk_interval_s: 0.25   # a SIGKILL loses at most this much
    drain_period_s: 0.02     # what waits on every topic is taken and written this often
