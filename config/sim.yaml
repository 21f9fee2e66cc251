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
  ros__parameters:
    autostart: true
    can_interface: slcan
    can_channel: /tmp/atrv_sim/default/can0
    can_bitrate: 500000
    slcan_sleep_after_open_s: 0.0
    reply_timeout_s: 0.03
    request_retries: 2
    poll_rate_hz: 100.0
    state_word_every_n: 10
    silent_after_failures: 3
    bus_silent_timeout_s: 1.0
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
    firmata_port: /tmp/atrv_sim/default/firmata
    firmata_baudrate: 57600
    pin_confirm_timeout_s: 1.0
    reengage_timeout_s: 2.0
    joint_state_rate_hz: 125.0
    diagnostics_rate_hz: 4.0

# ---- arm_emulator (atrv_sim) ----
arm_emulator:
  ros__parameters:
    device_dir: /tmp/atrv_sim/default
    can_device_name: can0
    firmata_device_name: firmata
    can_bitrate: 500000
    joint_names: [base_yaw_joint, wrist_yaw_joint, wrist_pitch_joint]
    module_ids: [13, 12, 11]
    start_angles_rad: [0.15, -0.1, 0.05]
    max_vel_radps: [1.0, 1.2, 1.2]
    max_acc_radps2: [2.0, 2.5, 2.5]
    min_pos_rad: [-3.0, -3.0, -2.1]
    max_pos_rad: [3.0, 3.0, 2.1]
    homing_vel_radps: 0.6
    clutched_joints: [base_yaw_joint, wrist_yaw_joint]
    solenoid_pins: [8, 9]
    lock_sensor_pins: [2, 3]
    magnet_pin: 10
    pin_travel_s: 0.08
    lock_tolerance_rad: 0.0174533
    spring_time_constant_s: 0.3
    step_rate_hz: 200.0
    ground_truth_rate_hz: 50.0
    silent_module_joint: wrist_yaw_joint

# ---- sim_world (atrv_sim) ----
sim_world:
  ros__parameters: {}
