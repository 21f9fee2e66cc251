# Parameters for the real robot: `ros2 run <pkg> <exe> --ros-args --params-file config/hardware.yaml`
# One section per node; each node rejects parameters it does not declare.

# ---- base_bridge (atrv_base_bridge) ----
base_bridge:
  ros__parameters: {}

# ---- arm_driver (clutch_arm_driver) ----
# Limits are intersected with the soft limits read from each module at start-up.
arm_driver:
  ros__parameters:
    autostart: false
    can_interface: socketcan
    can_channel: can0
    can_bitrate: 500000
    slcan_sleep_after_open_s: 2.0
    reply_timeout_s: 0.02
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
    firmata_port: /dev/ttyACM0
    firmata_baudrate: 57600
    pin_confirm_timeout_s: 1.0
    reengage_timeout_s: 2.0
    joint_state_rate_hz: 125.0
    diagnostics_rate_hz: 4.0
