<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aeroelastic_control</name>
  <version>0.1.0</version>
  <description>Flutter suppression and pitch control of a nonlinear pitch-plunge aeroelastic wing section:
    simulator node, Volterra-series MPC and LQR controller nodes swapped at runtime, MCAP recording,
    replay and offline RMSE analysis.</description>
  <maintainer email="aeroelastic-control@users.noreply.github.com">aeroelastic_control developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-osqp</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <!-- the live view's Foxglove WebSocket server (pip: foxglove-sdk) -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websocket</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
