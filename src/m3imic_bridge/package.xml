<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>m3imic_bridge</name>
  <version>0.1.0</version>
  <description>g1_bridge_node: /joint_command to the Unitree G1's LowCmd (CRC sealed) and LowState to /joint_states + /imu over DDS, without Unitree's SDK; watchdog, joint-limit and temperature cut-outs, operator enable.</description>
  <maintainer email="dev@m3imic.dev">M3imic developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>m3imic_core</exec_depend>
  <exec_depend>m3imic_msgs</exec_depend>
  <exec_depend>m3imic_ros</exec_depend>
  <exec_depend>unitree_hg</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
