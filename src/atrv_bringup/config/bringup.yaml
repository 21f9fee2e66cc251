# The bring-up: which nodes run, in start order, from which package and executable, with which
# params file, and which of them the lifecycle manager configures (all, in this order) and then
# activates (all, in this order). `door_trials` starts the first node and waits for it, then all
# the others at once (awaited in this order). One reader, atrv_bringup.description;
# launch/robot.launch.py, launch/sim.launch.py, the lifecycle manager (`bringup_variant`) and
# `door_trials demo` use it.
#
# A node runs in every variant unless `variants` names some. `optional_in` names the variants
# that run without the node where its package is not installed. `robot_description` is
# share/<package>/<path> of the URDF (xacro) that robot_state_publisher publishes.

variants:
  robot:
    params_file: hardware.yaml      # in share/atrv_bringup/config
  sim:
    params_file: sim.yaml

nodes:
  - name: sim_world                 # the hardware's stand-in: its device links must exist
    package: atrv_sim               # before the drivers open them
    executable: sim_world
    variants: [sim]
  # The arm is configured and activated before the base: it homes while the base's brake is on.
  - name: arm_driver
    package: clutch_arm_driver
    executable: arm_driver
    lifecycle: true
  - name: base_bridge
    package: atrv_base_bridge
    executable: base_bridge
    lifecycle: true
  # The recorder's phase subscription must be matched before a trial's first phase change
  # (DDS matching can take seconds on a loaded machine): door_trials waits for the recorder to
  # report the phase it sees before it starts a trial.
  - name: trial_recorder
    package: atrv_recorder
    executable: trial_recorder
  - name: door_opener
    package: door_opening_behavior
    executable: door_opener
  # Outlives the behaviour: latches /e_stop if door_opener dies mid-trial.
  - name: trial_watchdog
    package: atrv_bringup
    executable: trial_watchdog
  # Publishes /robot_description. In the simulated stack without it, sim_world publishes the
  # description of the robot it simulates on the same topic.
  - name: robot_state_publisher
    package: robot_state_publisher
    executable: robot_state_publisher
    robot_description: atrv_description/urdf/atrv.urdf.xacro
    optional_in: [sim]

# Started after the nodes; its node_names are the lifecycle nodes above, in order.
lifecycle_manager:
  name: lifecycle_manager
  package: atrv_bringup
  executable: lifecycle_manager
