# The robot's geometry: iRobot ATRV base + 2-joint arm on its rear (the paper's Section II.C).
# Read by one loader (atrv_common.profiles.load_robot_geometry) for the kinematics, the planner,
# door_opener and sim_world; every field is required. ROS params style under `/**:`; nested keys
# become dotted names (e.g. `arm.arm_length_m`). SI units, angles in radians.
#
# The paper's "platform point" is the theta4 axis (PR 90) on the base. base_link is the centre of
# the footprint on the ground, x forward (the drive-away direction), y left, z up (REP-103).
/**:
  ros__parameters:
    arm:
      arm_length_m: 0.43        # a: theta4 axis (PR 90) to theta3 axis (PW 70 main axis)
      hand_length_m: 0.127      # h: theta3 axis to the magnetic end effector face
      grasp_height_m: 0.89      # end effector height above the floor
      mount_x_m: -0.45          # theta4 axis in base_link: on the rear of the base (the rear
      mount_y_m: 0.0            #   edge is at -0.58); estimated, the paper gives no figure
      mount_z_m: 0.71           # top of the base
    base:
      footprint_length_m: 1.16  # along base_link x
      footprint_width_m: 0.81   # along base_link y
      height_m: 0.71
