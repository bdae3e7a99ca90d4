"""The whole stack in a full ROS 2 install:

    ros2 launch aeroelastic_control stack.launch.py

sim_node (realtime), lqr_node and volterra_mpc_node in hot standby, the flap
mux (Volterra MPC active, LQR fallback) and the recorder, each with its
parameter file from config/params/. Switch controllers with
``ros2 param set /flap_mux active_controller lqr``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node

PACKAGE = "aeroelastic_control"

#: (executable, node name, parameter file) of every node the stack starts.
NODES = [
    ("sim_node", "sim_node", "sim_node.yaml"),
    ("lqr_node", "lqr_node", "lqr.yaml"),
    ("volterra_mpc_node", "volterra_mpc_node", "volterra_mpc.yaml"),
    ("flap_mux", "flap_mux", "flap_mux.yaml"),
    ("recorder_node", "recorder_node", "recorder.yaml"),
]


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory(PACKAGE), "config", "params")
    nodes = [
        Node(package=PACKAGE, executable=exe, name=name, output="screen",
             parameters=[os.path.join(params, param_file)])
        for exe, name, param_file in NODES
    ]
    return LaunchDescription(nodes)
