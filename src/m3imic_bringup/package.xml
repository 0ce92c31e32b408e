<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>m3imic_bringup</name>
  <version>0.1.0</version>
  <description>The M3imic stack end to end: the demo (sim, reference and policy nodes in lockstep, the paper's metrics, video, error plot), the sim-to-sim parity check against the training environment, and the stack runner of the integration tests.</description>
  <maintainer email="dev@m3imic.dev">M3imic developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>m3imic_core</exec_depend>
  <exec_depend>m3imic_msgs</exec_depend>
  <exec_depend>m3imic_ros</exec_depend>
  <exec_depend>m3imic_sim</exec_depend>
  <exec_depend>m3imic_bridge</exec_depend>
  <exec_depend>m3imic_reference</exec_depend>
  <exec_depend>m3imic_controller</exec_depend>
  <exec_depend>m3imic_train</exec_depend>
  <exec_depend>m3imic_viewer</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
