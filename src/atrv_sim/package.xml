<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atrv_sim</name>
  <version>0.1.0</version>
  <description>MuJoCo world of the ATRV door opener and device emulators speaking rFLEX, PowerCube-over-SLCAN and StandardFirmata on pseudo-terminals.</description>
  <maintainer email="robotics@example.com">ATRV door-opener team</maintainer>
  <license>Apache-2.0</license>

  <!-- validation.py drives the simulated base as the bridge would, with the driver's codec -->
  <!-- no rosdep key: docker/Dockerfile skips it and installs it with pip -->

  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>atrv_common</exec_depend>
  <exec_depend>atrv_description</exec_depend>
  <exec_depend>python3-mujoco</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>atrv_testing</test_depend>
  <test_depend>python3-can</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-serial</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
