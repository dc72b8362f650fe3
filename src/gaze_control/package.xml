<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gaze_control</name>
  <version>0.1.0</version>
  <description>Estimators, hybrid adaptive controller, bring-up and experiments for the gaze head.</description>
  <maintainer email="gaze-head@example.org">gaze-head developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>gaze_msgs_py</exec_depend>
  <exec_depend>gaze_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
