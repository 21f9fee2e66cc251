# Parameters for the real robot: `ros2 launch atrv_bringup robot.launch.py` reads this file, or
# `ros2 run <pkg> <exe> --ros-args --params-file config/hardware.yaml` for each node.
# One section per node; each node rejects parameters it does not declare.

# ---- base_bridge (atrv_base_bridge) ----
base_bridge:
  ros__parameters:
    port: /dev/ttyUSB0
    baudrate: 115200
    # false: the lifecycle manager brings it up (or `ros2 lifecycle set /base_bridge configure`)
    autostart: false
    hardware_id: atrv-rflex
    # full-size ATRV (KTH driver); calibrate on the robot
    distance_units_per_m: 143214.0
    angle_units_per_rad: 37781.0
    max_speed_mps: 0.5
    max_turn_radps: 1.0
    max_accel_mps2: 0.7
    max_turn_accel_radps2: 2.6
    trans_torque: 30000
    rot_torque: 35000
    cmd_timeout_s: 0.25
    teleop_timeout_s: 0.25
    teleop_hold_s: 2.0
    resend_period_s: 0.05
    report_period_s: 0.1
    dio_report_period_s: 0.1
    status_period_s: 1.0
    joystick_poll_period_s: 0.2
    tx_stuffing: true
    zero_speed_workaround: false
    write_gap_s: 0.001
    reconnect_max_s: 1.0
    odom_frame: odom
    base_frame: base_link
    odom_max_jump_m: 0.5
    odom_max_jump_rad: 0.5
    odom_stale_s: 0.5
    # stops (e-stop, bumper, lost link): zero at this deceleration, then the brake once still
    e_stop_decel_mps2: 2.0
    e_stop_turn_decel_radps2: 4.0
    e_stop_brake_timeout_s: 1.5
    bumper_stop: true
    bumper_latch: true
    diagnostics_period_s: 1.0

# ---- arm_driver (clutch_arm_driver) ----
# Limits are intersected with the soft limits read from each module at start-up.
arm_driver:
  ros__parameters:
    autostart: false
    can_interface: socketcan
    can_channel: can0
    can_bitrate: 500000
    slcan_sleep_after_open_s: 2.0
    can_reconnect_max_s: 1.0
    reply_timeout_s: 0.02
    request_retries: 2
    poll_rate_hz: 100.0
    state_word_every_n: 10
    silent_after_failures: 3
    bus_silent_timeout_s: 1.0
    discovery_timeout_s: 1.0
    watchdog_period_s: 0.04       # module watchdog on: a dead driver stops the arm
    joint_names: [base_yaw_joint, wrist_yaw_joint, wrist_pitch_joint]
    module_ids: [13, 12, 11]
    min_pos_rad: [-2.9, -2.9, -2.0]
    max_pos_rad: [2.9, 2.9, 2.0]
    max_vel_radps: [0.8, 0.8, 0.8]
    max_acc_radps2: [1.3, 1.3, 1.3]
    home_on_activate: true
    homing_timeout_s: 15.0
    encoder_sees_joint_when_free: false
    clutched_joints: [base_yaw_joint, wrist_yaw_joint]
    solenoid_pins: [8, 9]
    lock_sensor_pins: [2, 3]
    magnet_pin: 10
    grasp_sensor_pin: 4         # grasp-contact sensor on the magnet face, HIGH = plate held; -1 = none
    grasp_confirm_timeout_s: 0.5
    firmata_port: /dev/ttyACM0
    firmata_baudrate: 57600
    firmata_boot_timeout_s: 5.0
    firmata_setup_attempts: 3
    firmata_confirm_timeout_s: 0.5
    pin_confirm_timeout_s: 1.0
    reengage_timeout_s: 2.0
    joint_state_rate_hz: 125.0
    diagnostics_rate_hz: 4.0

# ---- trial_recorder (atrv_recorder) ----
trial_recorder:
  ros__parameters:
    output_dir: trials
    compression: zstd
    chunk_size_bytes: 262144
    flush_interval_s: 1.0
    tail_s: 1.0
    result_wait_s: 30.0

# ---- door_opener (door_opening_behavior) ----
# The door's hinge in the odom frame: measure it per trial and pass it with -p on the command
# line. Drive-away limits stay within base_bridge's 0.5 m/s and 0.7 m/s^2 above until the base
# has been tried faster (the simulation runs the paper's 1 m/s).
door_opener:
  ros__parameters:
    object_profile: human
    doors_file: ''              # '' = atrv_bringup's installed doors.yaml
    robot_file: ''              # '' = atrv_bringup's installed robot.yaml
    door_x_m: 1.0
    door_y_m: -1.5
    door_yaw_rad: 0.0
    theta3_0: auto
    gamma: auto
    success_target: auto
    drive_speed_mps: 0.5
    drive_accel_mps2: 0.7
    # false until the corrected drive has been tried on this robot: it is measured in the
    # simulator only. auto takes the object profile's choice (doors.yaml), true forces it on
    course_correction: 'false'
    # after the release the base drives on this far along its heading, gently, while the pins
    # re-engage: the magnet face 15 cm off the plate and the free arm clear of the handle as
    # its springs swing it back (shortened where the wall or the object would come closer
    # than 5 cm)
    backoff_m: 0.15
    backoff_speed_mps: 0.2
    approach_speed_mps: 0.3
    approach_accel_mps2: 0.5
    approach_turn_rate_radps: 0.5
    # position_arm re-aims the magnet at the handle from where the base stopped; that takes up
    # about a centimetre at the planner's grasp poses (docs/robot-setup.md)
    approach_position_tolerance_m: 0.005
    approach_heading_tolerance_rad: 0.01
    approach_standoff_m: 0.5
    arm_move_duration_s: 2.0
    # the straight drive-away stops this short of the kinematic limit: the odometry's error
    # over a drive of 1-2 m (tyre slip, calibration) and the arm's slop; the simulator's exact
    # odometry takes the default 0.5 mm
    workspace_margin_m: 0.03
    tick_hz: 50.0
    teleop_hold_s: 2.0          # base_bridge's teleop_hold_s above

# ---- trial_watchdog (atrv_bringup) ----
# Latches /e_stop when door_opener falls silent mid-trial (not idle/done).
# door_opener's 'door_opener' status comes at 2 Hz: 1 s is two missed statuses.
trial_watchdog:
  ros__parameters:
    liveness_timeout_s: 1.0
    poll_period_s: 0.1
    diagnostics_period_s: 1.0

# ---- lifecycle_manager (atrv_bringup) ----
# Configures, then activates, the lifecycle nodes of bringup.yaml's robot variant, in its order
# (the launch file passes them as node_names); `ros2 service call /lifecycle_manager/startup
# std_srvs/srv/Trigger` when autostart is false.
lifecycle_manager:
  ros__parameters:
    bringup_variant: robot
    bringup_file: ''            # '' = atrv_bringup's installed bringup.yaml
    autostart: false
    service_timeout_s: 10.0
    transition_timeout_s: 30.0  # the arm homes in activate (homing_timeout_s 15 s)
    diagnostics_period_s: 1.0
