<?xml version="1.0"?>
<!-- The ATRV door opener: the iRobot ATRV base, the PR 90 on its rear (base_yaw_joint, theta4),
     the arm link (a), the PW 70 (wrist_yaw_joint, theta3, and wrist_pitch_joint), the hand (h)
     and the magnet. Every length and the mount come from robot.yaml; the joint names, the
     position limits and the velocity limits from the arm driver's section of its params file.
     Nothing of either is repeated here: only the sizes of the shapes drawn around the chain.

     The chain, as the kinematics (door_opening_behavior.kinematics) and the simulator see it:
     base_link is the centre of the footprint on the floor, x forward; the PR 90 axis stands on
     the top of the base at the mount and carries the arm at the magnet's height (grasp_height_m).
     With every joint at zero the arm and the hand point backward (-x of base_link, toward the
     door behind the robot). The two vertical joints turn about -z so that their positions are
     the paper's theta4 and theta3, which are measured along the chain from the door to the
     base; wrist_pitch_joint (the PW 70's second axis, held by its motor) tilts the hand about
     y, positive raising the magnet. -->
<robot name="atrv" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="robot_yaml" default="$(find atrv_bringup)/config/robot.yaml"/>
  <xacro:arg name="driver_params" default="$(find atrv_bringup)/config/hardware.yaml"/>
  <xacro:arg name="driver_section" default="arm_driver"/>

  <!-- robot.yaml and the driver's params are ROS params files: the one section's
       ros__parameters (robot.yaml: `/**`; the driver's: its node name, or /name). -->
  <xacro:property name="robot_doc" value="${xacro.load_yaml(xacro.arg('robot_yaml'))}"/>
  <xacro:property name="robot_params"
      value="${[s for s in robot_doc.values() if 'ros__parameters' in s][0]['ros__parameters']}"/>
  <xacro:property name="arm" value="${robot_params['arm']}"/>
  <xacro:property name="base" value="${robot_params['base']}"/>
  <xacro:property name="driver_doc" value="${xacro.load_yaml(xacro.arg('driver_params'))}"/>
  <xacro:property name="driver" value="${driver_doc.get(xacro.arg('driver_section'),
      driver_doc.get('/' + xacro.arg('driver_section')))['ros__parameters']}"/>

  <xacro:property name="a" value="${arm['arm_length_m']}"/>
  <xacro:property name="h" value="${arm['hand_length_m']}"/>
  <!-- the arm's plane above the top of the base, where the PR 90 stands -->
  <xacro:property name="arm_above_mount" value="${arm['grasp_height_m'] - arm['mount_z_m']}"/>

  <!-- Sizes of the shapes only (collision and visual); they are no link length. -->
  <xacro:property name="pr90_radius" value="0.05"/>
  <xacro:property name="arm_radius" value="0.025"/>
  <xacro:property name="pw70_radius" value="0.045"/>
  <xacro:property name="pw70_height" value="0.1"/>
  <xacro:property name="hand_radius" value="0.018"/>
  <xacro:property name="magnet_radius" value="0.025"/>
  <xacro:property name="magnet_thickness" value="0.012"/>
  <!-- The driver commands positions and speeds only and no torque limit is configured
       anywhere, so none is claimed: 0 means not modelled. -->
  <xacro:property name="effort_not_modelled" value="0"/>

  <material name="atrv_red"><color rgba="0.75 0.15 0.1 1"/></material>
  <material name="module_grey"><color rgba="0.2 0.2 0.25 1"/></material>
  <material name="link_grey"><color rgba="0.35 0.35 0.4 1"/></material>
  <material name="magnet_blue"><color rgba="0.1 0.1 0.6 1"/></material>

  <xacro:macro name="shape" params="xyz rpy material *geometry">
    <visual>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <xacro:insert_block name="geometry"/>
      <material name="${material}"/>
    </visual>
    <collision>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <xacro:insert_block name="geometry"/>
    </collision>
  </xacro:macro>

  <!-- A cylinder lying along -x of its link from 0 to -length. -->
  <xacro:macro name="rod" params="length radius material">
    <xacro:shape xyz="${-length / 2} 0 0" rpy="0 ${pi / 2} 0" material="${material}">
      <geometry><cylinder radius="${radius}" length="${length}"/></geometry>
    </xacro:shape>
  </xacro:macro>

  <!-- The driver's soft limits of `joint` (its index in the driver's joint_names). -->
  <xacro:macro name="driver_limit" params="joint">
    <xacro:property name="i" value="${driver['joint_names'].index(joint)}"/>
    <limit lower="${driver['min_pos_rad'][i]}" upper="${driver['max_pos_rad'][i]}"
           velocity="${driver['max_vel_radps'][i]}" effort="${effort_not_modelled}"/>
  </xacro:macro>

  <link name="base_link">
    <xacro:shape xyz="0 0 ${base['height_m'] / 2}" rpy="0 0 0" material="atrv_red">
      <geometry>
        <box size="${base['footprint_length_m']} ${base['footprint_width_m']} ${base['height_m']}"/>
      </geometry>
    </xacro:shape>
  </link>

  <!-- The PR 90 stands on the top of the base and carries the arm at the magnet's height. -->
  <joint name="arm_mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="arm_mount_link"/>
    <origin xyz="${arm['mount_x_m']} ${arm['mount_y_m']} ${arm['mount_z_m']}" rpy="0 0 0"/>
  </joint>
  <link name="arm_mount_link">
    <xacro:shape xyz="0 0 ${arm_above_mount / 2}" rpy="0 0 0" material="module_grey">
      <geometry><cylinder radius="${pr90_radius}" length="${arm_above_mount}"/></geometry>
    </xacro:shape>
  </link>

  <joint name="base_yaw_joint" type="revolute">
    <parent link="arm_mount_link"/>
    <child link="arm_link"/>
    <origin xyz="0 0 ${arm_above_mount}" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <xacro:driver_limit joint="base_yaw_joint"/>
  </joint>
  <link name="arm_link">
    <xacro:rod length="${a}" radius="${arm_radius}" material="link_grey"/>
  </link>

  <joint name="wrist_yaw_joint" type="revolute">
    <parent link="arm_link"/>
    <child link="wrist_link"/>
    <origin xyz="${-a} 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <xacro:driver_limit joint="wrist_yaw_joint"/>
  </joint>
  <link name="wrist_link">
    <xacro:shape xyz="0 0 0" rpy="0 0 0" material="module_grey">
      <geometry><cylinder radius="${pw70_radius}" length="${pw70_height}"/></geometry>
    </xacro:shape>
  </link>

  <joint name="wrist_pitch_joint" type="revolute">
    <parent link="wrist_link"/>
    <child link="hand_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <xacro:driver_limit joint="wrist_pitch_joint"/>
  </joint>
  <link name="hand_link">
    <xacro:rod length="${h}" radius="${hand_radius}" material="link_grey"/>
  </link>

  <!-- The magnet's face, h from the theta3 axis: the point the kinematics put on the plate. -->
  <joint name="magnet_joint" type="fixed">
    <parent link="hand_link"/>
    <child link="magnet_link"/>
    <origin xyz="${-h} 0 0" rpy="0 0 0"/>
  </joint>
  <link name="magnet_link">
    <xacro:shape xyz="${magnet_thickness / 2} 0 0" rpy="0 ${pi / 2} 0" material="magnet_blue">
      <geometry><cylinder radius="${magnet_radius}" length="${magnet_thickness}"/></geometry>
    </xacro:shape>
  </link>
</robot>
