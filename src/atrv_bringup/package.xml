<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>atrv_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the ATRV door opener: the params files, installed to share/.</description>
  <maintainer email="robotics@example.com">ATRV door-opener team</maintainer>
  <license>Apache-2.0</license>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
