# Parameters for the simulated robot (atrv_sim): the same nodes as on the robot, pointed at the
# emulators' pseudo-terminals. Only device paths and timing-related values differ from hardware.yaml.

# ---- base_bridge (atrv_base_bridge) ----
base_bridge:
  ros__parameters:
    port: /tmp/atrv_sim/default/rflex
    baudrate: 115200
    # no lifecycle manager in simulation: configure + activate at start-up
    autostart: true
    hardware_id: atrv-rflex-sim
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
    tx_stuffing: true
    zero_speed_workaround: false
    write_gap_s: 0.001
    reconnect_max_s: 1.0
    odom_frame: odom
    base_frame: base_link
    odom_max_jump_m: 0.5
    odom_max_jump_rad: 0.5
    odom_stale_s: 0.5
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
    plant_rate_hz: 200.0
    ground_truth_rate_hz: 20.0
    garbage_bytes: 64
    diagnostics_period_s: 1.0

# ---- arm_driver (clutch_arm_driver) ----
arm_driver:
  ros__parameters: {}

# ---- arm_emulator (atrv_sim) ----
arm_emulator:
  ros__parameters: {}

# ---- sim_world (atrv_sim) ----
sim_world:
  ros__parameters: {}
