# Door and drawer profiles: the paper's test objects (Section III), read by one loader
# (atrv_common.profiles.load_objects) for the kinematics, the planner, door_opener and sim_world.
# ROS params style under `/**:` so any node can take `--params-file config/doors.yaml`; nested
# keys become dotted parameter names (e.g. `human.radius_m`). SI units, angles in radians.
#
# Kinematic frame of a door (docs/architecture.md, Frames): origin on the hinge axis, X along the closed door
# toward the handle, Y toward the pull side (where the robot stands), Z up; theta1 > 0 opens the
# door toward the robot. A drawer's frame: origin on the handle's slide line at the closed front,
# Y = pull direction.
#
# Fields of a profile (every one required; a door has no drawer fields and the other way round):
#   kind                      door (revolute hinge) | drawer (prismatic slide)
#   radius_m                  door: d, hinge axis to the handle root, along the closed door
#   travel_m                  drawer: full slide travel
#   knob_m                    k, handle standoff from the door/drawer face toward the pull side
#   hinge_side                right | left: where the hinge is as seen from the pull side (the
#                             robot's side). The kinematic frame above is a right-hinged door. A
#                             left-hinged door's own frame keeps Y toward the pull side and is
#                             right-handed, so its handle is on -X: the mirror image X -> -X, in
#                             which theta3, theta4 and gamma change sign (door_opening_behavior
#                             hinge.py). door_opener's door pose is this frame's pose in odom.
#   opens_toward              pull: the door swings toward the robot (the only case modelled)
#   stop_angle_rad            hinge stop: the door cannot open further (<= pi). The leaf lies flat
#                             on the wall face at pi; 175 deg is past every straight-drive
#                             prediction of the paper's objects (at most 149 deg, human door)
#   mass_kg                   door leaf / drawer mass (sim)
#   damping                   door: hinge damping N m s/rad; drawer: slide damping N s/m (sim)
#   closer_stiffness          door: closer spring N m/rad toward shut; drawer: N/m (0 = none) (sim)
#   leaf_width_m              door leaf, hinge to free edge (>= radius_m) (sim)
#   leaf_height_m, leaf_thickness_m   door leaf box (sim)
#   front_width_m, front_height_m, front_thickness_m   drawer front box (sim)
#   handle_height_m           height of the handle plate the magnet grasps (the paper: 0.89 m)
#   success_criterion         clearance (eq. 9) | angle | travel_fraction (drawers)
#   success_clearance_m       eq. 9 projected opening (default 0.66 m)
#   success_angle_rad         fixed success angle (cabinet: 90 deg, it is narrower than a robot)
#   success_travel_fraction   drawer: fraction of travel_m (0.75 -> 43.4 cm of 57.8 cm)
#   course_correction         true: door_opener's course_correction auto may course-correct
#                             this object's drive-away, on a start pose whose straight drive
#                             falls short and whose corrected one opens further (the base then
#                             curves, so the floor beside the door's swing must be free);
#                             false: auto drives it straight. True where the corrected
#                             full-stack sweeps met their targets; a drawer must be false
/**:
  ros__parameters:
    object_names: [cabinet, human, human_left, cage, drawer]
    cabinet:
      kind: door
      radius_m: 0.39
      knob_m: 0.03
      hinge_side: right
      opens_toward: pull
      stop_angle_rad: 3.054326        # 175 deg: 5 deg short of the wall face
      mass_kg: 3.0
      damping: 0.2
      closer_stiffness: 0.0
      leaf_width_m: 0.43
      leaf_height_m: 0.70
      leaf_thickness_m: 0.018
      handle_height_m: 0.89
      success_criterion: angle
      success_clearance_m: 0.66
      success_angle_rad: 1.5708       # 90 deg
      success_travel_fraction: 0.75
      course_correction: false        # not swept course-corrected
    human:
      kind: door
      radius_m: 0.88
      knob_m: 0.03
      hinge_side: right
      opens_toward: pull
      stop_angle_rad: 3.054326        # 175 deg: 5 deg short of the wall face
      mass_kg: 20.0
      damping: 1.0
      closer_stiffness: 0.0
      leaf_width_m: 0.93
      leaf_height_m: 2.00
      leaf_thickness_m: 0.04
      handle_height_m: 0.89
      success_criterion: clearance    # eq. 9: 75.5 deg
      success_clearance_m: 0.66
      success_angle_rad: 1.5708
      success_travel_fraction: 0.75
      course_correction: true         # docs/sweep-human-corrected.md
    human_left:                       # the human door hinged on the other side
      kind: door
      radius_m: 0.88
      knob_m: 0.03
      hinge_side: left
      opens_toward: pull
      stop_angle_rad: 3.054326        # 175 deg: 5 deg short of the wall face
      mass_kg: 20.0
      damping: 1.0
      closer_stiffness: 0.0
      leaf_width_m: 0.93
      leaf_height_m: 2.00
      leaf_thickness_m: 0.04
      handle_height_m: 0.89
      success_criterion: clearance    # eq. 9: 75.5 deg
      success_clearance_m: 0.66
      success_angle_rad: 1.5708
      success_travel_fraction: 0.75
      course_correction: true         # the human door mirrored (hinge.py)
    cage:
      kind: door
      radius_m: 1.79
      knob_m: 0.03
      hinge_side: right
      opens_toward: pull
      stop_angle_rad: 3.054326        # 175 deg: 5 deg short of the wall face
      mass_kg: 30.0
      damping: 2.0
      closer_stiffness: 0.0
      leaf_width_m: 1.84
      leaf_height_m: 2.00
      leaf_thickness_m: 0.03
      handle_height_m: 0.89
      success_criterion: clearance    # eq. 9: 50.9 deg
      success_clearance_m: 0.66
      success_angle_rad: 1.5708
      success_travel_fraction: 0.75
      course_correction: false        # breaks away at 1 m/s^2 with delays (README)
    drawer:
      kind: drawer
      travel_m: 0.578
      knob_m: 0.03
      hinge_side: right               # unused for a drawer; kept so every profile has it
      opens_toward: pull
      mass_kg: 5.0
      damping: 5.0
      closer_stiffness: 0.0
      front_width_m: 0.50
      front_height_m: 0.25
      front_thickness_m: 0.02
      handle_height_m: 0.89
      success_criterion: travel_fraction
      success_clearance_m: 0.66
      success_angle_rad: 1.5708
      success_travel_fraction: 0.75   # 43.4 cm
      course_correction: false        # a straight slide: nothing to correct
