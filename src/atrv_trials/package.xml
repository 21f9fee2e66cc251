<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atrv_trials</name>
  <version>0.1.0</version>
  <description>Offline tooling: the door_trials CLI, trial analysis, plots, simulated-stack runs.</description>
  <maintainer email="robotics@example.com">ATRV door-opener team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>atrv_base_bridge</exec_depend>
  <exec_depend>atrv_bringup</exec_depend>
  <exec_depend>atrv_common</exec_depend>
  <exec_depend>atrv_description</exec_depend>
  <exec_depend>atrv_recorder</exec_depend>
  <exec_depend>atrv_sim</exec_depend>
  <exec_depend>clutch_arm_driver</exec_depend>
  <exec_depend>door_opening_behavior</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2-support</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>atrv_testing</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-rosbags</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
