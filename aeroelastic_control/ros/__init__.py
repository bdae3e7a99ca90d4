"""The ROS 2 adapters: every node of the stack, its ``main()``, and the rclpy helpers they share.

Nodes are thin: each wraps a core of :mod:`~aeroelastic_control.loop`, the plant or a controller.

* nodes: :mod:`~aeroelastic_control.ros.controller_node` (the base of every controller's node),
  :mod:`~aeroelastic_control.ros.mux_node`, :mod:`~aeroelastic_control.ros.recorder_node`,
  :mod:`~aeroelastic_control.ros.estimator_node`, :mod:`~aeroelastic_control.ros.open_loop_node`,
  :mod:`~aeroelastic_control.ros.live_view_node`, and :mod:`~aeroelastic_control.ros.stack_container` (the
  nodes of a run composed in one process, with :mod:`~aeroelastic_control.ros.intra_process` delivery);
* shared: :mod:`~aeroelastic_control.ros.node_main` (start, spin, clean stop),
  :mod:`~aeroelastic_control.ros.lean_executor` (the executor node_main spins a node on),
  :mod:`~aeroelastic_control.ros.messages` (QoS profiles, stamps, messages),
  :mod:`~aeroelastic_control.ros.readers_gate`, :mod:`~aeroelastic_control.ros.writer_check` (inputs from
  their writers only), :mod:`~aeroelastic_control.ros.dds_profile` (the Fast DDS profile of a run's
  processes);
* tools: :mod:`~aeroelastic_control.ros.replay` (republish a bag), :mod:`~aeroelastic_control.ros.run_to_bag`
  (an in-process run as the bag the stack would record), :mod:`~aeroelastic_control.ros.switch_client`
  (the runtime swap as a parameter client).

May import: the base, the plant, :mod:`~aeroelastic_control.loop`, :mod:`~aeroelastic_control.bag` and
:mod:`~aeroelastic_control.simulation` (scenarios). rclpy and the message packages are imported here and in
:mod:`~aeroelastic_control.rosrun` only.
"""
