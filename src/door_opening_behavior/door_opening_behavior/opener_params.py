"""door_opener parameters (ROS-free): the one list the node declares and the orchestration
(`door_trials demo/sweep`, tests) checks its overrides against, so a misspelt name fails before
any process starts."""

from __future__ import annotations

import math

from atrv_common.params import ParamSpec
from door_opening_behavior.trial_types import MAX_BACKOFF_M

# The names the orchestration sets per trial.
OBJECT_PROFILE = 'object_profile'
THETA3_0 = 'theta3_0'
GAMMA = 'gamma'
COURSE_CORRECTION = 'course_correction'
AUTO = 'auto'
DOOR_POSE = ('door_x_m', 'door_y_m', 'door_yaw_rad')

D = 'double'
PARAMS = [
    ParamSpec('object_profile', 'string', 'human', 'door/drawer profile name in doors_file'),
    ParamSpec('doors_file', 'string', '',
              'door and drawer profiles ("" = atrv_bringup\'s doors.yaml)'),
    ParamSpec('robot_file', 'string', '',
              'arm geometry and mount ("" = atrv_bringup\'s robot.yaml)'),
    ParamSpec('door_x_m', D, 1.0, 'door frame origin (hinge axis) in odom, x'),
    ParamSpec('door_y_m', D, 0.0, 'door frame origin (hinge axis) in odom, y'),
    ParamSpec('door_yaw_rad', D, 0.0, 'door frame +X in odom: along the wall, +Y toward the '
              'robot (so toward the handle for a right hinge, away from it for a left one)',
              min=-math.pi, max=math.pi),
    ParamSpec('theta3_0', 'string', 'auto', "initial theta3 in rad in the door's own frame "
              "(negated for a left hinge), or 'auto' (planner)", typed_as_text=True),
    ParamSpec('gamma', 'string', 'auto', "path angle gamma in rad in the door's own frame "
              "(negated for a left hinge), or 'auto' (planner)", typed_as_text=True),
    ParamSpec('success_target', 'string', 'auto',
              "opening that counts as success (rad; m for a drawer), or 'auto' (profile)",
              typed_as_text=True),
    ParamSpec('drive_speed_mps', D, 1.0, 'drive-away speed', min=0.01, max=1.0),
    ParamSpec('drive_accel_mps2', D, 1.0, 'drive-away acceleration', min=0.01, max=1.0),
    ParamSpec('course_correction', 'string', AUTO,
              'true: re-plan the drive-away heading from the door estimate on every tick, so '
              'the base curves (corrected.py; docs/kinematics.md); false: drive straight; '
              "auto: course-correct a start pose whose straight drive is predicted to fall "
              "short and whose corrected one to open further, where the object profile's "
              "course_correction allows it (doors.yaml)",
              choices=(AUTO, 'true', 'false'), typed_as_text=True),
    ParamSpec('magnet_hold_force_n', D, 150.0, "the magnet's pull-off force (sim_world's "
              'breakaway_force_n): course correction keeps the handle\'s predicted load under '
              'a fraction of it (load.py)', min=1.0, max=10000.0),
    ParamSpec('approach_speed_mps', D, 0.3, 'approach top speed', min=0.01, max=1.0),
    ParamSpec('approach_accel_mps2', D, 0.5, 'approach acceleration', min=0.01, max=1.0),
    ParamSpec('approach_turn_rate_radps', D, 0.6, 'approach turn rate', min=0.01, max=2.0),
    ParamSpec('approach_turn_accel_radps2', D, 1.0, 'approach turn acceleration', min=0.01,
              max=5.0),
    ParamSpec('approach_position_tolerance_m', D, 0.005, 'the approach ends this close to the '
              'grasp pose (re-plans beyond twice it); the re-aim takes up about 1 cm',
              min=0.002, max=0.2),
    ParamSpec('approach_heading_tolerance_rad', D, 0.01, 'the approach ends with the heading '
              'this close to the grasp pose\'s', min=0.001, max=0.2),
    ParamSpec('approach_standoff_m', D, 0.5, 'least straight last stretch into the grasp pose '
              '(longer where the robot could not turn clear of the wall)', min=0.0, max=3.0),
    ParamSpec('max_hand_tilt_rad', D, 0.26, 'position_arm re-aims the magnet at the handle from '
              'the reached base pose; more hand tilt than this aborts', min=0.0, max=1.0),
    ParamSpec('min_reach_slack_m', D, 0.008, 'a start pose whose arm would hold the handle '
              'closer than this to its full reach (theta3_0 near 0) is planned at the nearest '
              'theta3_0 that leaves it: the approach stops millimetres off, and the magnet '
              'pulls in over 5 mm; 0 = as asked', min=0.0, max=0.05),
    ParamSpec('wrist_pitch_rad', D, 0.0, 'the fixed second PW 70 axis', min=-1.6, max=1.6),
    ParamSpec('grasp_search_along_m', D, 0.02, 'no contact after the grasp settle time: the '
              'guarded search sweeps the magnet this far into the door (and backs off this far '
              'to move across); 0 = no search, grasp failed', min=0.0, max=0.1),
    ParamSpec('grasp_search_across_m', D, 0.02, 'the search\'s columns reach this far either '
              'side of the estimated plate centre', min=0.0, max=0.1),
    ParamSpec('grasp_search_step_m', D, 0.02, 'between the search\'s columns (no more than the '
              'width over which the magnet holds the plate, or a plate between two columns '
              'is missed)', min=0.005, max=0.05),
    ParamSpec('grasp_search_standoff_m', D, 0.0, 'the arm goes out (and position_arm re-aims '
              'it) with the magnet this far in front of the handle plate; the grasp closes it '
              'by the search\'s first sweep (0: aimed onto the plate, the search only after no '
              'contact for the settle time)', min=0.0, max=0.1),
    ParamSpec('grasp_search_speed_mps', D, 0.015, 'the magnet\'s speed on the search\'s sweeps '
              'along the normal (the arm stops a sensor latency after contact)', min=0.002,
              max=0.1),
    ParamSpec('grasp_search_contact_latency_s', D, 0.03, 'from the magnet sticking to the '
              'grasp sensor\'s word reaching door_opener: on contact the arm goes back to where '
              'it was this long before', min=0.0, max=0.5),
    ParamSpec('grasp_search_reposition_speed_mps', D, 0.06, 'the magnet\'s speed backing off '
              'and across, clear of the plate', min=0.005, max=0.2),
    ParamSpec('arm_move_duration_s', D, 2.0, 'position_arm ramp time', min=0.1, max=30.0),
    ParamSpec('joint_tolerance_rad', D, 0.026, 'grasp angles reached within', min=0.001,
              max=0.3),
    ParamSpec('approach_timeout_s', D, 60.0, '', min=0.1, max=600.0),
    ParamSpec('position_arm_timeout_s', D, 15.0, '', min=0.1, max=120.0),
    ParamSpec('grasp_timeout_s', D, 3.0, '', min=0.1, max=60.0),
    ParamSpec('disengage_timeout_s', D, 3.0, '', min=0.1, max=60.0),
    ParamSpec('drive_away_timeout_s', D, 10.0, '', min=0.1, max=120.0),
    ParamSpec('release_timeout_s', D, 3.0, '', min=0.1, max=60.0),
    ParamSpec('reengage_timeout_s', D, 10.0, '', min=0.1, max=120.0),
    ParamSpec('abort_cleanup_timeout_s', D, 10.0, '', min=0.1, max=120.0),
    ParamSpec('release_settle_s', D, 0.5, 'springs return the joints', min=0.0, max=10.0),
    ParamSpec('backoff_m', D, 0.15, 'after the release the base drives this much further '
              'along its heading while the pins re-engage (shortened to stay clear of the wall '
              'and the object; 0 = none)', min=0.0, max=MAX_BACKOFF_M),
    ParamSpec('backoff_speed_mps', D, 0.2, 'that back-off\'s top speed (at drive_accel_mps2)',
              min=0.01, max=1.0),
    ParamSpec('odom_timeout_s', D, 0.5, 'odometry older than this is lost (timed afresh '
              'after a stall of this process: a tick later than half of it)', min=0.05,
              max=5.0),
    ParamSpec('source_grace_s', D, 1.0, 'time for the base bridge to select autonomy',
              min=0.1, max=10.0),
    ParamSpec('odom_late_s', D, 0.3, 'odometry older than this is late: the drive-away does '
              'not speed up or judge progress by it, and it cannot confirm the base stopped',
              min=0.05, max=5.0),
    ParamSpec('stopped_speed_mps', D, 0.02, 'the grasp rule: the magnet is released only once '
              'fresh odometry shows the base below this speed', min=0.001, max=0.2),
    ParamSpec('stopped_turn_rate_radps', D, 0.05, 'and below this turn rate', min=0.001,
              max=0.5),
    ParamSpec('stopped_dwell_s', D, 0.3, 'and for this long', min=0.0, max=5.0),
    ParamSpec('joint_states_timeout_s', D, 0.5, 'no /joint_states for this long: arm driver '
              'gone', min=0.05, max=10.0),
    ParamSpec('attached_timeout_s', D, 3.0, 'no /arm/gripper/attached (republished every '
              'second) for this long: arm driver gone', min=0.5, max=30.0),
    ParamSpec('diagnostics_timeout_s', D, 3.0, "no /diagnostics status from arm_driver or "
              "base_bridge for this long: that driver is gone", min=0.5, max=30.0),
    ParamSpec('recorder_timeout_s', D, 3.0, 'no trial_recorder status for this long: recorder '
              'stopped (noted in the result; the trial goes on)', min=0.5, max=30.0),
    ParamSpec('teleop_hold_s', D, 2.0, "as base_bridge's: a start is refused until this long "
              'after teleop (or the joystick) was last the active source', min=0.0, max=30.0),
    ParamSpec('progress_tolerance_m', D, 0.15, 'stall/breakaway: travel mismatch allowed',
              min=0.01, max=2.0),
    ParamSpec('breakaway_joint_tolerance_rad', D, 0.17, '', min=0.01, max=1.5),
    ParamSpec('workspace_margin_m', D, 0.0005, 'the straight drive-away plans its speed to stop '
              'this short of the kinematic limit (odometry and model error)', min=0.0, max=0.5),
    ParamSpec('workspace_creep_mps', D, 0.01, 'least speed of that approach until it is there',
              min=0.001, max=0.1),
    ParamSpec('tick_hz', D, 50.0, 'sequencer rate', min=5.0, max=500.0),
]


def course_correction_for(value: str, profile_allows: bool) -> bool | None:
    """door_opener's `course_correction` ('auto', 'true', 'false') as SequencerConfig and the
    planner take it: True, False, or None (the planner course-corrects a pose where that
    helps, `door_estimator.course_correction_helps`), which auto is where the object profile's
    own `course_correction` allows it."""
    if value == AUTO:
        return None if profile_allows else False
    return value == 'true'
