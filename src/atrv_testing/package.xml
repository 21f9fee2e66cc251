<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atrv_testing</name>
  <version>0.1.0</version>
  <description>Test support: independent MCAP readers (a recorded trial read back by mcap-ros2 and rosbags) and the hypothesis profiles of the suite.</description>
  <maintainer email="robotics@example.com">ATRV door-opener team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-hypothesis</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
