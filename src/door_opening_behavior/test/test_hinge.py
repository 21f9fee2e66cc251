"""Left-hinged doors: the plan for a left door is the mirror image of the right door's plan.

The mirror X -> -X of the door frame: the same opening, theta3 / theta4 / gamma and every turn
negated, poses in the door frame reflected, base motions with their sideways part and turn
negated. The sequencer in process on a left door does what it does on the right one, mirrored.
"""

import dataclasses
import math

import numpy as np
import pytest
from door_opener_fakes import run_plan_from_grasp

from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.hinge import LEFT, RIGHT, hinge_mirror, hinge_side
from door_opening_behavior.kinematics import load_objects, load_robot

OBJECTS = load_objects()
ROBOT = load_robot()
RIGHT_DOOR, LEFT_DOOR = OBJECTS['human'], OBJECTS['human_left']
DOOR = Pose2D(1.0, -1.5, 0.3)        # the hinge in odom, yawed so no axis lines up by chance
PITCH = 'wrist_pitch_joint'


def _same_pose(a: Pose2D, b: Pose2D) -> None:
    assert (a.x_m, a.y_m) == pytest.approx((b.x_m, b.y_m), abs=1e-9)
    assert math.remainder(a.yaw_rad - b.yaw_rad, math.tau) == pytest.approx(0.0, abs=1e-9)


def _negated(joints: dict, expected: dict) -> None:
    assert set(joints) == set(expected)
    for name, value in joints.items():
        want = expected[name] if name == PITCH else -expected[name]
        assert math.remainder(value - want, math.tau) == pytest.approx(0.0, abs=1e-9), name


def _plans(theta3_rad, gamma_rad, **kwargs):
    """(right plan, left plan) for the same door pose; the left one at the negated angles."""
    kw = dict(speed_mps=1.0, accel_mps2=1.0, **kwargs)
    right = plan_trial(RIGHT_DOOR, ROBOT, DOOR, theta3_rad, gamma_rad, **kw)
    left = plan_trial(LEFT_DOOR, ROBOT, DOOR,
                      None if theta3_rad is None else -theta3_rad,
                      None if gamma_rad is None else -gamma_rad, **kw)
    return right, left


def test_mirror_maps_are_their_own_inverse_and_agree_with_composition():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a = Pose2D(*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi))
        m = Pose2D(*rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi))
        _same_pose(LEFT.pose(LEFT.pose(a)), a)
        _same_pose(LEFT.motion(LEFT.motion(m)), m)
        # a pose moved by a motion, mirrored = the mirrored pose moved by the mirrored motion
        _same_pose(LEFT.pose(a.compose(m)), LEFT.pose(a).compose(LEFT.motion(m)))
        _same_pose(RIGHT.pose(a), a)
    assert LEFT.angle(0.4) == -0.4 and RIGHT.angle(0.4) == 0.4
    assert math.copysign(1.0, LEFT.angle(0.0)) == 1.0      # no -0 in what is printed
    joints = {'base_yaw_joint': 0.3, 'wrist_yaw_joint': -0.2, PITCH: 0.1}
    assert LEFT.joints(joints) == pytest.approx({'base_yaw_joint': -0.3, 'wrist_yaw_joint': 0.2,
                                                PITCH: 0.1}, abs=1e-12)
    square = np.array([[0.5, 0.0], [2.0, 0.0], [2.0, 1.0], [0.5, 1.0]])
    assert LEFT.polygon(square).tolist() == [[-0.5, 1.0], [-2.0, 1.0], [-2.0, 0.0], [-0.5, 0.0]]
    tilted = dataclasses.replace(ROBOT, mount_y_m=0.05)
    assert LEFT.robot(tilted).mount_y_m == -0.05 and RIGHT.robot(tilted) is tilted


def test_hinge_side_comes_from_the_profile_and_a_bad_one_is_refused():
    assert hinge_side(LEFT_DOOR) == 'left' and hinge_mirror(LEFT_DOOR) is LEFT
    assert hinge_mirror(RIGHT_DOOR) is RIGHT
    # a drawer slides straight out: its side mirrors nothing
    drawer = dataclasses.replace(OBJECTS['drawer'], hinge_side='left')
    assert hinge_mirror(drawer) is RIGHT
    odd = dataclasses.replace(OBJECTS['human'], name='odd', hinge_side='top')
    with pytest.raises(ValueError, match="odd.hinge_side must be one of right, left, got 'top'"):
        plan_trial(odd, ROBOT, DOOR, None, None, speed_mps=1.0, accel_mps2=1.0)


def test_auto_plan_for_the_left_door_is_the_mirror_image_of_the_right_doors():
    right, left = _plans(None, None)
    assert right.theta3_0_rad > 0 and right.gamma_rad > 0
    assert (left.theta3_0_rad, left.gamma_rad) == (-right.theta3_0_rad, -right.gamma_rad)
    assert left.predicted_max_opening == right.predicted_max_opening
    assert left.predicted_success and left.success_target == right.success_target
    assert left.planned_by == right.planned_by and left.drive_speed_mps == right.drive_speed_mps
    assert left.limit_reason == right.limit_reason and left.object_name == 'human_left'
    # grasp and pre-grasp poses: reflected in the door frame; arm targets negated
    for pose in ('grasp_pose', 'pre_grasp_pose'):
        _same_pose(getattr(left, pose).relative_to(DOOR),
                   LEFT.pose(getattr(right, pose).relative_to(DOOR)))
    assert left.grasp_pose.relative_to(DOOR).x_m < 0 < right.grasp_pose.relative_to(DOOR).x_m
    _negated(left.arm_targets, right.arm_targets)
    assert left.arm_targets[PITCH] == right.arm_targets[PITCH]


@pytest.mark.parametrize('theta3_deg, gamma_deg', [(0, 60), (30, 30), (60, 30)])
def test_left_estimate_along_mirrored_motions_is_the_right_ones_with_joints_negated(
        theta3_deg, gamma_deg):
    right, left = _plans(math.radians(theta3_deg), math.radians(gamma_deg))
    assert left.predicted_max_opening == right.predicted_max_opening
    steps = 0
    for s in np.linspace(0.0, 1.5, 76):
        motion = Pose2D(float(s), 0.05 * float(s), 0.2 * float(s))   # a slight left curve
        want, got = right.estimate(motion), left.estimate(LEFT.motion(motion))
        assert (got is None) == (want is None), s
        if want is None:
            break
        steps += 1
        assert got.opening == pytest.approx(want.opening, abs=1e-9)
        _negated(dict(got.joints), dict(want.joints))
        assert left.travel_ok(float(s)) == right.travel_ok(float(s))
    assert steps > 10


def test_arm_re_aim_from_a_missed_stop_is_mirrored():
    right, left = _plans(math.radians(30), math.radians(60))
    off = Pose2D(0.003, -0.002, 0.004)        # the approach stopped a little off the grasp
    want = right.arm_targets_at(right.grasp_pose.compose(off))
    got = left.arm_targets_at(left.grasp_pose.compose(LEFT.motion(off)))
    assert want is not None and got is not None
    _negated(got, want)
    assert left.arm_targets_at(left.grasp_pose.compose(Pose2D(0.3, 0.0, 0.0))) is None


def test_course_correction_turns_the_other_way_on_the_left_door():
    right, left = _plans(math.radians(30), math.radians(30), course_correction=True)
    for s in (0.0, 0.1, 0.3):
        motion = Pose2D(s, 0.0, 0.0)
        right.estimate(motion)
        left.estimate(motion)
        want, got = right.course(motion, s), left.course(LEFT.motion(motion), s)
        assert want.curvature_per_m != 0.0
        assert got.curvature_per_m == pytest.approx(-want.curvature_per_m, abs=1e-12)
        assert got.room_m == pytest.approx(want.room_m) and got.limit == want.limit


def test_a_robot_with_its_arm_off_centre_sees_the_mirrored_mount():
    """The physical robot with its arm mount at +y at a left door is the mirror image of one
    with the mount at -y at a right door."""
    kw = dict(speed_mps=1.0, accel_mps2=1.0)
    plus = dataclasses.replace(ROBOT, mount_y_m=0.04)
    minus = dataclasses.replace(ROBOT, mount_y_m=-0.04)
    right = plan_trial(RIGHT_DOOR, minus, DOOR, math.radians(30), math.radians(60), **kw)
    left = plan_trial(LEFT_DOOR, plus, DOOR, math.radians(-30), math.radians(-60), **kw)
    _same_pose(left.grasp_pose.relative_to(DOOR), LEFT.pose(right.grasp_pose.relative_to(DOOR)))
    motion = Pose2D(0.2, 0.0, 0.0)
    assert left.estimate(LEFT.motion(motion)).opening == pytest.approx(
        right.estimate(motion).opening, abs=1e-9)
    # and not the mirror of the same robot: the mount offset matters
    same = plan_trial(RIGHT_DOOR, plus, DOOR, math.radians(30), math.radians(60), **kw)
    assert abs(same.grasp_pose.relative_to(DOOR).x_m
               + left.grasp_pose.relative_to(DOOR).x_m) > 1e-3


def test_a_right_doors_angles_on_the_left_door_are_refused_in_its_own_terms():
    """theta3 0 / gamma 90 deg on the right door drives along the wall; on the left door the
    same pose is at gamma -90 deg, and the message says so."""
    with pytest.raises(ValueError, match='theta3_0 0.0 deg, gamma -90.0 deg cannot be reached'):
        plan_trial(LEFT_DOOR, ROBOT, DOOR, 0.0, -math.pi / 2, speed_mps=1.0, accel_mps2=1.0)
    # the right door's numbers on the left door ask the base to push the door shut
    plan = plan_trial(LEFT_DOOR, ROBOT, DOOR, math.radians(33), math.radians(78),
                      speed_mps=1.0, accel_mps2=1.0)
    assert not plan.predicted_success


def _in_process_trial(profile, theta3_deg, gamma_deg, course_correction):
    plan = plan_trial(profile, ROBOT, DOOR, math.radians(theta3_deg), math.radians(gamma_deg),
                      speed_mps=0.5, accel_mps2=1.0, course_correction=course_correction)
    robot, _, result = run_plan_from_grasp(plan, speed_mps=0.5,
                                           course_correction=course_correction)
    return robot, result


@pytest.mark.parametrize('course_correction', [False, True], ids=['straight', 'corrected'])
def test_the_sequencer_opens_the_left_door_as_the_mirror_of_the_right(course_correction):
    theta3, gamma = (30, 30) if course_correction else (30, 60)
    right_robot, right = _in_process_trial(RIGHT_DOOR, theta3, gamma, course_correction)
    left_robot, left = _in_process_trial(LEFT_DOOR, -theta3, -gamma, course_correction)
    assert right.outcome == left.outcome == 'success', (right.reason, left.reason)
    assert left.max_opening == pytest.approx(right.max_opening, abs=1e-6)
    assert left.time_to_success_s == pytest.approx(right.time_to_success_s, abs=1e-6)
    # where the base ended: reflected in the door frame (a corrected drive curved the other way)
    _same_pose(left_robot.pose.relative_to(DOOR), LEFT.pose(right_robot.pose.relative_to(DOOR)))
    turned = math.remainder(left_robot.pose.yaw_rad - left.plan.grasp_pose.yaw_rad, math.tau)
    assert (turned < -math.radians(5)) if course_correction else abs(turned) < 1e-9
