<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>m3imic_controller</name>
  <version>0.1.0</version>
  <description>The 50 Hz multi-modal M3imic policy node: loads the exported policy artifact, builds the training observation from /joint_states, /imu and the active reference modality, and publishes soft-limit-clamped G1 joint commands behind a WAIT/RAMP/STANDBY/TRACKING/DAMPING safety state machine.</description>
  <maintainer email="dev@m3imic.dev">M3imic developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>m3imic_msgs</exec_depend>
  <exec_depend>m3imic_ros</exec_depend>
  <exec_depend>m3imic_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
