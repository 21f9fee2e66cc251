<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>door_opening_behavior</name>
  <version>0.1.0</version>
  <description>Runtime door-opening behaviour: kinematics, planner, door estimate, approach, the trial sequencer and the door_opener node.</description>
  <maintainer email="robotics@example.com">ATRV door-opener team</maintainer>
  <license>Apache-2.0</license>

  <!-- no rosdep keys: docker/Dockerfile skips them and installs them with pip -->

  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>atrv_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>atrv_testing</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
