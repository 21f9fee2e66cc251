<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atrv_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the ATRV door opener: params files, bring-up description, launch files, lifecycle manager, trial watchdog.</description>
  <maintainer email="robotics@example.com">ATRV door-opener team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>atrv_base_bridge</exec_depend>
  <exec_depend>atrv_common</exec_depend>
  <exec_depend>atrv_description</exec_depend>
  <exec_depend>atrv_recorder</exec_depend>
  <exec_depend>clutch_arm_driver</exec_depend>
  <exec_depend>door_opening_behavior</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
