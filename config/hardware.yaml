# Parameters for the real robot: `ros2 run <pkg> <exe> --ros-args --params-file config/hardware.yaml`
# One section per node; each node rejects parameters it does not declare.

# ---- base_bridge (atrv_base_bridge) ----
base_bridge:
  ros__parameters: {}

# ---- arm_driver (clutch_arm_driver) ----
arm_driver:
  ros__parameters: {}

# ---- trial_recorder (door_opening_behavior) ----
trial_recorder:
  ros__parameters:
    output_dir: trials
    compression: zstd
    chunk_size_bytes: 262144
    flush_interval_s: 1.0
    tail_s: 1.0
