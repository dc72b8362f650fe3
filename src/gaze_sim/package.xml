<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gaze_sim</name>
  <version>0.1.0</version>
  <description>Simulated pan-tilt motor/encoder driver: the plant of eq. (5) with saturation and quantisation.</description>
  <maintainer email="gaze-head@example.org">gaze-head developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>gaze_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
