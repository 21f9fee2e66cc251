# Parameters for the simulated robot (atrv_sim): the same nodes as on the robot, pointed at the
# emulators' pseudo-terminals. Only device paths and timing-related values differ from hardware.yaml.

# ---- base_bridge (atrv_base_bridge) ----
base_bridge:
  ros__parameters:
    port: /tmp/atrv_sim/default/rflex
    baudrate: 115200
    # true: started on its own (the tests) it configures and activates itself; the bring-up
    # (launch files, `door_trials demo`) sets it false and the lifecycle manager drives it
    autostart: true
    hardware_id: atrv-rflex-sim
    distance_units_per_m: 143214.0
    angle_units_per_rad: 37781.0
    # the paper's drive-away runs at 1 m/s, 1 m/s^2 (door_opener drive_speed/accel must not
    # exceed these; `door_trials` checks)
    max_speed_mps: 1.0
    max_turn_radps: 1.0
    max_accel_mps2: 1.0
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
    # a lost link (no rFLEX report this long) stops the base; on the simulated stack the
    # emulator's reports pause up to ~0.5 s when the machine is overloaded (bench_odom_timing)
    odom_stale_s: 1.0
    # stops (e-stop, bumper, lost link): zero at this deceleration, then the brake once still
    e_stop_decel_mps2: 2.0
    e_stop_turn_decel_radps2: 4.0
    e_stop_brake_timeout_s: 1.5
    bumper_stop: true
    bumper_latch: true
    diagnostics_period_s: 1.0

# ---- rflex_emulator (atrv_sim) ----
rflex_emulator:
  ros__parameters:
    device_dir: /tmp/atrv_sim/default
    device_name: rflex
    distance_units_per_m: 143214.0
    angle_units_per_rad: 37781.0
    command_timeout_s: 0.5
    battery_volts: 26.4
    brake_on_at_start: true
    stuff_replies: true
    brake_stops_motion: true    # false: the brake only disables the drive, the base coasts
    coast_decel_mps2: 0.5
    coast_decel_radps2: 1.0
    plant_rate_hz: 200.0
    ground_truth_rate_hz: 20.0
    garbage_bytes: 64
    diagnostics_period_s: 1.0

# ---- arm_driver (clutch_arm_driver) ----
arm_driver:
  ros__parameters:
    autostart: true             # as base_bridge's
    can_interface: slcan
    can_channel: /tmp/atrv_sim/default/can0
    can_bitrate: 500000
    slcan_sleep_after_open_s: 0.0
    can_reconnect_max_s: 1.0
    reply_timeout_s: 0.03
    request_retries: 2
    poll_rate_hz: 100.0
    state_word_every_n: 10
    silent_after_failures: 3
    bus_silent_timeout_s: 1.0
    discovery_timeout_s: 1.0
    watchdog_period_s: 0.0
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
    firmata_port: /tmp/atrv_sim/default/firmata
    firmata_baudrate: 57600
    firmata_boot_timeout_s: 5.0
    firmata_setup_attempts: 3
    firmata_confirm_timeout_s: 0.5
    pin_confirm_timeout_s: 1.0
    reengage_timeout_s: 2.0
    joint_state_rate_hz: 125.0
    diagnostics_rate_hz: 4.0

# ---- arm_emulator (atrv_sim) ----
# Joints, module ids, CAN bit rate and Firmata pins are arm_driver's above (driver_params_file
# '' = the params file this node was started with, section driver_section); below, the emulated
# modules' own settings.
arm_emulator:
  ros__parameters:
    device_dir: /tmp/atrv_sim/default
    can_device_name: can0
    firmata_device_name: firmata
    driver_params_file: ''
    driver_section: arm_driver
    start_angles_rad: [0.15, -0.1, 0.05]
    max_vel_radps: [1.0, 1.2, 1.2]
    max_acc_radps2: [2.0, 2.5, 2.5]
    min_pos_rad: [-3.0, -3.0, -2.1]
    max_pos_rad: [3.0, 3.0, 2.1]
    homing_vel_radps: 0.6
    pin_travel_s: 0.08
    lock_tolerance_rad: 0.0174533
    spring_time_constant_s: 0.3
    step_rate_hz: 200.0
    ground_truth_rate_hz: 50.0
    silent_module_joint: wrist_yaw_joint
    module_watchdog_timeout_s: 0.25
    firmata_boot_s: 0.3         # a real board boots 1-3 s on open; shorter keeps the suite fast

# ---- sim_world (atrv_sim) ----
# The MuJoCo world (1 kHz, paced to wall-clock time) behind the rFLEX, PowerCube-over-SLCAN and
# Firmata emulators. Device links appear in device_dir; the drivers above point at them. Frames:
# the door frame (origin on the hinge axis, X toward the handle, Y toward the robot). The PowerCube
# modules and the Firmata board are wired as arm_driver's section says (see arm_emulator).
sim_world:
  ros__parameters:
    device_dir: /tmp/atrv_sim/default
    rflex_device_name: rflex
    can_device_name: can0
    firmata_device_name: firmata
    robot_file: ''              # '' = atrv_bringup's installed robot.yaml
    doors_file: ''              # '' = atrv_bringup's installed doors.yaml
    driver_params_file: ''      # '' = this file (its arm_driver section)
    driver_section: arm_driver
    object: human               # cabinet | human | human_left | cage | drawer
    start_mode: grasp           # grasp: paper start pose; pose: start_x/y/yaw, arm at 0
    start_theta3_rad: 0.0
    start_gamma_rad: 0.5236     # 30 deg
    start_x_m: 0.4
    start_y_m: 1.6
    start_yaw_rad: 1.5708
    door_opening: 0.0
    timestep_s: 0.001
    real_time_rate: 1.0
    breakaway_force_n: 150.0
    breakaway_torque_nm: 50.0
    weak_magnet_factor: 0.1
    pin_travel_s: 0.08
    lock_tolerance_rad: 0.0174533
    ground_truth_rate_hz: 50.0
    diagnostics_period_s: 1.0
    distance_units_per_m: 143214.0
    angle_units_per_rad: 37781.0
    command_timeout_s: 0.5
    battery_volts: 26.4
    brake_on_at_start: true
    stuff_replies: true
    brake_stops_motion: true    # false: the brake only disables the drive, the base coasts
    coast_decel_mps2: 0.5
    coast_decel_radps2: 1.0
    garbage_bytes: 64
    # wheel odometry of the skid-steer base: encoders over-read distance and turn by these
    # fractions, plus noise (1 sigma after 1 m / 1 rad). A calibrated ATRV: 0.01-0.02, a few
    # %, 0.001-0.005, 0.002-0.01; zero here, because the approach absorbs only part of that
    # (README, Simulation; the demo's test runs on noise 0.001 / 0.002)
    wheel_slip_fraction: 0.0
    yaw_slip_fraction: 0.0
    encoder_noise_m_per_sqrt_m: 0.0
    encoder_noise_rad_per_sqrt_rad: 0.0
    odometry_noise_seed: 1
    max_vel_radps: [1.0, 1.2, 1.2]
    max_acc_radps2: [2.0, 2.5, 2.5]
    min_pos_rad: [-3.0, -3.0, -2.1]
    max_pos_rad: [3.0, 3.0, 2.1]
    homing_vel_radps: 0.6
    homed_at_start: false
    silent_module_joint: wrist_yaw_joint
    module_watchdog_timeout_s: 0.25
    firmata_boot_s: 0.3         # a real board boots 1-3 s on open; shorter keeps the suite fast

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
# The door's hinge in the odom frame (the robot starts at the odom origin facing +x). The full
# stack (`door_trials demo/sweep`, tests/stack.py) derives sim_world's object and spawn pose
# (start_mode pose) from these values (trial_stack.stack_parameters): set the door here only.
door_opener:
  ros__parameters:
    object_profile: human
    doors_file: ''              # '' = atrv_bringup's installed doors.yaml
    robot_file: ''              # '' = atrv_bringup's installed robot.yaml
    # drive_away's stall check compares the commanded travel (wall clock) with odometry; a
    # simulator starved of CPU on a loaded host runs below real time and its base falls
    # behind the ramp by 0.2 m and more, so the simulated stack allows 0.25 m (robot: 0.15)
    progress_tolerance_m: 0.25
    door_x_m: 1.0
    door_y_m: -1.5
    door_yaw_rad: 0.0
    theta3_0: auto            # rad, or auto (planner)
    gamma: auto               # rad, or auto (planner)
    success_target: auto      # rad (m for a drawer), or auto (eq. 9 / 90 deg / 75 %)
    drive_speed_mps: 1.0
    drive_accel_mps2: 1.0
    # auto: the object profile's choice (doors.yaml; on for the human doors, off for the
    # others); true / false force it
    course_correction: auto
    # after the release the base drives on this far along its heading, gently, while the pins
    # re-engage: the magnet face 15 cm off the plate and the free arm clear of the handle as
    # its springs swing it back (shortened where the wall or the object would come closer
    # than 5 cm)
    backoff_m: 0.15
    backoff_speed_mps: 0.2
    # the approach at base_bridge's limits above (its turn acceleration a little below)
    approach_speed_mps: 1.0
    approach_accel_mps2: 1.0
    approach_turn_rate_radps: 1.0
    approach_turn_accel_radps2: 2.5
    # position_arm re-aims the magnet at the handle from where the base stopped; that takes up
    # about a centimetre at the planner's grasp poses (docs/robot-setup.md)
    approach_position_tolerance_m: 0.005
    approach_heading_tolerance_rad: 0.01
    approach_standoff_m: 0.5
    arm_move_duration_s: 2.0
    tick_hz: 50.0
    # The simulated stack shares two cores between MuJoCo at 1 kHz and five processes; /odom
    # (10 Hz) has been seen to pause for 0.5 s there with every process running (cause not
    # found). The robot keeps the 0.5 s default (hardware.yaml).
    odom_timeout_s: 1.0
    # likewise for the arm driver's 125 Hz /joint_states (arm driver gone after this long)
    joint_states_timeout_s: 1.0
    teleop_hold_s: 2.0          # base_bridge's teleop_hold_s above

# ---- trial_watchdog (atrv_bringup) ----
# Latches /e_stop when door_opener falls silent mid-trial (not idle/done).
# door_opener's 'door_opener' status comes at 2 Hz. The simulated stack's two shared cores
# stall processes for up to 0.5 s (see odom_timeout_s above): 1.5 s keeps a stall from
# latching the e-stop; the robot keeps 1.0 s (hardware.yaml).
trial_watchdog:
  ros__parameters:
    liveness_timeout_s: 1.5
    poll_period_s: 0.1
    diagnostics_period_s: 1.0

# ---- lifecycle_manager (atrv_bringup) ----
# bringup.yaml's sim variant; `door_trials demo` passes node_names and calls ~/startup itself.
lifecycle_manager:
  ros__parameters:
    bringup_variant: sim
    bringup_file: ''            # '' = atrv_bringup's installed bringup.yaml
    autostart: false
    service_timeout_s: 10.0
    transition_timeout_s: 30.0  # the arm homes in activate (homing_timeout_s 15 s)
    diagnostics_period_s: 1.0
