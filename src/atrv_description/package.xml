<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atrv_description</name>
  <version>0.1.0</version>
  <description>Robot description of the ATRV door opener: a xacro of the base and the arm, its lengths from robot.yaml and its joint limits from the arm driver.</description>
  <maintainer email="robotics@example.com">ATRV door-opener team</maintainer>
  <license>Apache-2.0</license>

  <!-- the xacro reads atrv_bringup's robot.yaml and hardware.yaml by default: found through
       the ament index at run time, like every reader of the bring-up's files -->

  <exec_depend>atrv_common</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>xacro</exec_depend>

  <test_depend>door_opening_behavior</test_depend>
  <test_depend>python3-mujoco</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>urdfdom_py</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
