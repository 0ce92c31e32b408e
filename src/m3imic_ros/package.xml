<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>m3imic_ros</name>
  <version>0.1.0</version>
  <description>The ROS side every M3imic node shares: message fields to NumPy and back (stamps, wxyz quaternions, poses), the reference messages' encoders and decoder, and the nodes' main loop.</description>
  <maintainer email="dev@m3imic.dev">M3imic developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>m3imic_core</exec_depend>
  <exec_depend>m3imic_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
