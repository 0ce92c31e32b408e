<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>m3imic_reference</name>
  <version>0.1.0</version>
  <description>Reference sources of the M3imic policy: G1 joint clip replay, SMPL-X (AMASS) human pose playback and end-effector references from live mocap/VR or from a G1 clip, each publishing the H = 10 / delta = 2 window at 50 Hz.</description>
  <maintainer email="dev@m3imic.dev">M3imic developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>m3imic_msgs</exec_depend>
  <exec_depend>m3imic_ros</exec_depend>
  <exec_depend>m3imic_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
