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

# ---- trial_recorder (door_opening_behavior) ----
trial_recorder:
  ros__parameters:
    output_dir: trials
    compression: zstd
    chunk_size_bytes: 262144
    flush_interval_s: 1.0
    tail_s: 1.0
