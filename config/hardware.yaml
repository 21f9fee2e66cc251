# Parameters for the real robot: `ros2 run <pkg> <exe> --ros-args --params-file config/hardware.yaml`
# One section per node; each node rejects parameters it does not declare.

# ---- base_bridge (atrv_base_bridge) ----
base_bridge:
  ros__parameters: {}

# ---- arm_driver (clutch_arm_driver) ----
arm_driver:
  ros__parameters: {}
