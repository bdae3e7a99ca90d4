"""``rosrun.plan.ros_args``: every parameter the runner hands a node arrives with its type, as rcl parses it.

The runner starts each node with ``--ros-args -p name:=value``; rcl parses each value as YAML with its own rules.
A run id is 12 hex digits (``new_run_id``); one of decimal digits with a leading zero (``033790058497``, about
one run in 4,000) is a plain string to PyYAML, which left it bare, and a double to rcl, and the mux refused to
start ("Trying to set parameter 'run_id' to '33790058497.0' of type 'DOUBLE'": seen in a loaded slow pass).
Here rclpy itself parses the arguments and the parameters are declared as the nodes declare them.
"""

from __future__ import annotations

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.exceptions import InvalidParameterTypeException  # noqa: E402

from aeroelastic_control.rosrun.plan import ros_args  # noqa: E402

VALUES = {"run_id": "033790058497", "name": "1e5", "yes": "true", "quote": "it's", "airspeed": 12.5,
          "steps": 1000, "flag": True, "peers": ["lqr_controller", "0123"], "state": [0.0, 0.0873, 0.0, 0.0]}


def _declared(args: list[str], values: dict) -> dict:
    context = rclpy.context.Context()
    rclpy.init(args=args, context=context)
    try:
        node = rclpy.create_node("ros_args_probe", context=context)
        try:
            return {k: node.declare_parameter(k, v).value for k, v in values.items()}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_every_value_arrives_with_its_type():
    got = _declared(["probe"] + ros_args(VALUES), {k: type(v)() if not isinstance(v, list) else v
                                                    for k, v in VALUES.items()})
    assert got == {k: (list(v) if isinstance(v, list) else v) for k, v in VALUES.items()}


def test_a_bare_numeric_looking_string_is_what_rcl_refuses():
    # The precondition of the fix: rcl reads the bare digits as a double.
    with pytest.raises(InvalidParameterTypeException):
        _declared(["probe", "--ros-args", "-p", "run_id:=033790058497"], {"run_id": ""})
