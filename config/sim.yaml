# Parameters for the simulated robot (atrv_sim): the same nodes as on the robot, pointed at the
# emulators' pseudo-terminals. Only device paths and timing-related values differ from hardware.yaml.

# ---- base_bridge (atrv_base_bridge) ----
base_bridge:
  ros__parameters: {}

# ---- rflex_emulator (atrv_sim) ----
rflex_emulator:
  ros__parameters: {}

# ---- arm_driver (clutch_arm_driver) ----
arm_driver:
  ros__parameters: {}

# ---- arm_emulator (atrv_sim) ----
arm_emulator:
  ros__parameters: {}

# ---- sim_world (atrv_sim) ----
sim_world:
  ros__parameters: {}

# ---- door_opener (door_opening_behavior) ----
# The door's hinge in the odom frame (the robot starts at the odom origin facing +x): sim_world
# must place the same door at the same spot relative to the robot's spawn pose.
door_opener:
  ros__parameters:
    object_profile: human
    objects_file: config/doors.yaml
    robot_file: config/robot.yaml
    door_x_m: 1.0
    door_y_m: -1.5
    door_yaw_rad: 0.0
    theta3_0: auto            # rad, or auto (planner)
    gamma: auto               # rad, or auto (planner)
    success_target: auto      # rad (m for a drawer), or auto (eq. 9 / 90 deg / 75 %)
    drive_speed_mps: 1.0
    drive_accel_mps2: 1.0
    course_correction: false
    approach_speed_mps: 0.3
    approach_accel_mps2: 0.5
    approach_turn_rate_radps: 0.6
    arm_move_duration_s: 2.0
    tick_hz: 50.0
