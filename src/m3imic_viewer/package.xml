<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>m3imic_viewer</name>
  <version>0.1.0</version>
  <description>The browser 3D view of the M3imic stack (viser): the G1 posed from /joint_states and the base pose, the reference as a ghost, the policy's status, buttons for the policy's services.</description>
  <maintainer email="dev@m3imic.dev">M3imic developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>m3imic_core</exec_depend>
  <exec_depend>m3imic_msgs</exec_depend>
  <exec_depend>m3imic_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
