"""The operator's start: the robot placed and the handle grasped by hand, the door inferred from
where the arm holds the plate, and the trial run from there (grasp onwards) or refused.

The inference is checked two ways: against `plan_trial` (a grasp built for a known door pose is
inferred back to that pose, both hinge sides) and against the arm's chain written out here
(the inferred door's plate is where the magnet is, its normal along the hand).
"""

import math
import re

import pytest
from door_opener_fakes import FakeRobot, run

from atrv_common.profiles import load_objects
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import (
    door_pose_from_grasp,
    plan_from_grasp,
    plan_trial,
)
from door_opening_behavior.kinematics import load_robot, model_for
from door_opening_behavior.sequencer import Phase, Sequencer, SequencerConfig

OBJECTS = load_objects()
ROBOT = load_robot()
DOORS = (Pose2D(1.0, -1.5, 0.3), Pose2D(-2.2, 0.7, -2.5))
POSES_DEG = ((30, 60), (0, 30), (45, 45), (60, 10), (10, 80), (90, 0))
B4, B3 = 'base_yaw_joint', 'wrist_yaw_joint'


def _same_pose(a: Pose2D, b: Pose2D, tol: float = 1e-9) -> None:
    assert (a.x_m, a.y_m) == pytest.approx((b.x_m, b.y_m), abs=tol)
    assert math.remainder(a.yaw_rad - b.yaw_rad, math.tau) == pytest.approx(0.0, abs=tol)


def _own(name: str, deg: float) -> float:
    """An angle of the paper in the door's own frame: negated for a left hinge."""
    return math.radians(-deg if OBJECTS[name].hinge_side == 'left' else deg)


def _grasp(name: str, door: Pose2D, theta3_deg: float, gamma_deg: float):
    """The plan of a normal trial; its grasp pose and arm angles are the operator's grasp."""
    return plan_trial(OBJECTS[name], ROBOT, door, _own(name, theta3_deg), _own(name, gamma_deg),
                      speed_mps=1.0, accel_mps2=1.0, at_grasp=True)


@pytest.mark.parametrize('name', ['human', 'human_left', 'cabinet', 'drawer'])
@pytest.mark.parametrize('door', DOORS)
@pytest.mark.parametrize('theta3_deg, gamma_deg', POSES_DEG)
def test_the_door_pose_is_inferred_back_from_the_grasp(name, door, theta3_deg, gamma_deg):
    plan = _grasp(name, door, theta3_deg, gamma_deg)
    joints = plan.arm_targets
    inferred = door_pose_from_grasp(OBJECTS[name], ROBOT, plan.grasp_pose, joints[B4],
                                    joints[B3])
    _same_pose(inferred, door)


@pytest.mark.parametrize('name', ['human', 'human_left'])
@pytest.mark.parametrize('theta3_deg, gamma_deg', POSES_DEG)
def test_the_inferred_plate_is_where_the_arm_holds_the_magnet(name, theta3_deg, gamma_deg):
    """The chain base -> theta4 axis -> theta3 axis -> magnet written out (phi from +Y, as in
    the paper), against the plate of the inferred door: the handle at (+-d, k) of the door's
    own frame, the hand along its +Y."""
    door = DOORS[0]
    plan = _grasp(name, door, theta3_deg, gamma_deg)
    base, joints = plan.grasp_pose, plan.arm_targets
    inferred = door_pose_from_grasp(OBJECTS[name], ROBOT, base, joints[B4], joints[B3])
    px, py, phi = ROBOT.platform_pose(base.x_m, base.y_m, base.yaw_rad)
    t13 = phi - joints[B4]
    wx, wy = px + ROBOT.arm.arm_m * math.sin(t13), py - ROBOT.arm.arm_m * math.cos(t13)
    hand = t13 - joints[B3]
    mx, my = wx + ROBOT.arm.hand_m * math.sin(hand), wy - ROBOT.arm.hand_m * math.cos(hand)
    profile = OBJECTS[name]
    side = -1.0 if profile.hinge_side == 'left' else 1.0
    plate = inferred.compose(Pose2D(side * profile.radius_m, profile.knob_m, 0.0))
    assert (mx, my) == pytest.approx((plate.x_m, plate.y_m), abs=1e-9)
    normal = math.atan2(wy - my, wx - mx)          # plate -> wrist: the door's +Y
    assert math.remainder(normal - inferred.yaw_rad - math.pi / 2, math.tau) == \
        pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize('name', ['human', 'human_left'])
def test_plan_from_grasp_drives_from_where_the_robot_stands(name):
    plan = _grasp(name, DOORS[1], 30, 60)
    joints = {**plan.arm_targets, 'wrist_pitch_joint': 0.02}
    start = plan_from_grasp(OBJECTS[name], ROBOT, plan.grasp_pose, joints, speed_mps=0.5,
                            accel_mps2=1.0)
    assert start.refusal is None, start.refusal
    _same_pose(start.door_in_odom, DOORS[1])
    got = start.plan
    _same_pose(got.grasp_pose, plan.grasp_pose)
    assert got.arm_targets == joints                   # the arm stays where the operator put it
    assert got.theta3_0_rad == pytest.approx(_own(name, 30))
    assert got.gamma_rad == pytest.approx(_own(name, 60))
    assert got.pre_grasp_pose is None and got.arm_targets_at is None
    assert got.predicted_success and got.planned_by.startswith('operator grasp')
    assert got.estimate(Pose2D(0.0, 0.0, 0.0)).opening == pytest.approx(0.0, abs=1e-9)


def test_plan_from_grasp_needs_the_arm_joints():
    with pytest.raises(ValueError, match='wrist_yaw_joint'):
        plan_from_grasp(OBJECTS['human'], ROBOT, Pose2D(0, 0, 0),
                        {B4: 0.5, B3: math.nan}, speed_mps=1.0, accel_mps2=1.0)


@pytest.mark.parametrize('name', ['human', 'human_left'])
def test_a_grasp_whose_drive_falls_short_is_refused_with_a_heading_that_succeeds(name):
    plan = _grasp(name, DOORS[0], 0, 0)
    start = plan_from_grasp(OBJECTS[name], ROBOT, plan.grasp_pose, plan.arm_targets,
                            speed_mps=1.0, accel_mps2=1.0)
    model = model_for(OBJECTS[name], ROBOT.arm)
    predicted = model.predict_straight(0.0, 0.0).max_opening
    assert math.degrees(predicted) < 75.5
    assert f'predicted to open {math.degrees(predicted):.1f} deg' in start.refusal
    assert 'short of the target 75.5 deg' in start.refusal and 'not started' in start.refusal
    gamma_deg = float(re.search(r'gamma (-?\d+\.\d) deg would succeed', start.refusal)[1])
    assert (gamma_deg < 0) == (name == 'human_left')
    assert model.predict_straight(0.0, math.radians(abs(gamma_deg))).success


def test_a_grasp_reached_too_late_to_brake_is_refused_with_a_speed_that_succeeds():
    """30 / 60 reaches the target 1.13 m into its 1.37 m: from 1 m/s at 1 m/s^2 the drive must
    begin braking before then and stops short (the sequencer's braking rule)."""
    plan = _grasp('human', DOORS[0], 30, 60)
    start = plan_from_grasp(OBJECTS['human'], ROBOT, plan.grasp_pose, plan.arm_targets,
                            speed_mps=1.0, accel_mps2=1.0)
    assert 'too late to stop inside the arm workspace' in start.refusal, start.refusal
    assert 'drive_speed_mps 0.80 is predicted to succeed' in start.refusal
    slower = plan_from_grasp(OBJECTS['human'], ROBOT, plan.grasp_pose, plan.arm_targets,
                             speed_mps=0.5, accel_mps2=0.7)
    assert slower.refusal is None


def test_course_correction_takes_a_grasp_the_straight_drive_cannot():
    plan = _grasp('human', DOORS[0], 30, 30)
    kwargs = dict(speed_mps=0.3, accel_mps2=0.5)
    straight = plan_from_grasp(OBJECTS['human'], ROBOT, plan.grasp_pose, plan.arm_targets,
                               **kwargs)
    assert 'course_correction on is predicted to succeed' in straight.refusal
    corrected = plan_from_grasp(OBJECTS['human'], ROBOT, plan.grasp_pose, plan.arm_targets,
                                course_correction=True, **kwargs)
    assert corrected.refusal is None and corrected.plan.course is not None
    auto = plan_from_grasp(OBJECTS['human'], ROBOT, plan.grasp_pose, plan.arm_targets,
                           course_correction=None, **kwargs)
    assert auto.refusal is None and auto.plan.course is not None
    assert auto.plan.planned_by.startswith('operator grasp')
    assert 'course-corrected: predicted to open' in auto.plan.planned_by


def test_auto_drives_a_grasp_straight_where_the_straight_drive_succeeds():
    plan = _grasp('human', DOORS[0], 30, 60)
    auto = plan_from_grasp(OBJECTS['human'], ROBOT, plan.grasp_pose, plan.arm_targets,
                           speed_mps=0.5, accel_mps2=0.7, course_correction=None)
    assert auto.refusal is None and auto.plan.course is None
    assert 'driven straight: that is predicted to reach the target' in auto.plan.planned_by


def test_course_correction_that_falls_short_too_is_refused():
    plan = _grasp('human', DOORS[0], 0, 0)
    start = plan_from_grasp(OBJECTS['human'], ROBOT, plan.grasp_pose, plan.arm_targets,
                            speed_mps=0.3, accel_mps2=0.5, course_correction=True)
    assert 'and the course-corrected one' in start.refusal
    assert 'course_correction on' not in start.refusal


# -- the sequencer from the grasp ------------------------------------------------------------------
def _placed(theta3_deg=30, gamma_deg=60, robot=None, **cfg):
    """(sequencer, robot, plan): the fake robot standing at an operator's grasp, magnet off."""
    door = DOORS[0]
    grasp = _grasp('human', door, theta3_deg, gamma_deg)
    robot = robot or FakeRobot()
    robot.pose = grasp.grasp_pose
    robot.joint.update(grasp.arm_targets)
    robot.joint_target = dict(robot.joint)
    start = plan_from_grasp(OBJECTS['human'], ROBOT, robot.pose, robot.observe().joints,
                            speed_mps=0.5, accel_mps2=1.0)
    assert start.refusal is None, start.refusal
    plan = start.plan
    seq = Sequencer(SequencerConfig(**cfg))
    seq.setup(robot)
    return seq, robot, plan


def _phases(outputs):
    seen = []
    for _, out in outputs:
        if not seen or seen[-1] != out.phase:
            seen.append(out.phase)
    return seen


@pytest.mark.parametrize('magnet_on', [False, True])
def test_from_the_grasp_the_trial_skips_approach_and_position_arm(magnet_on):
    seq, robot, plan = _placed()
    robot.magnet = magnet_on
    ok, msg = seq.start_from_grasp(plan, robot.observe())
    assert ok and msg.startswith('trial started from the grasp'), msg
    outputs, result = run(seq, robot)
    assert _phases(outputs) == [Phase.GRASP, Phase.DISENGAGE, Phase.DRIVE_AWAY, Phase.RELEASE,
                                Phase.REENGAGE, Phase.DONE]
    assert result.outcome == 'success', result.reason
    assert result.key_values()['started_from'] == 'grasp'
    assert robot.arm_cmd_log == []                      # the arm was never moved
    assert robot.calls[0] == ('gripper', True)          # the magnet on first, whatever it was
    assert robot.cmd == (0.0, 0.0) and robot.clutch_engaged and not robot.magnet


def test_a_normal_trial_says_it_started_with_the_approach():
    seq, robot, plan = _placed()
    normal = plan_trial(OBJECTS['human'], ROBOT, DOORS[0], math.radians(30), math.radians(60),
                        speed_mps=0.5, accel_mps2=1.0)
    assert seq.start(normal, robot.observe())[0]
    _, result = run(seq, robot)
    assert result.key_values()['started_from'] == 'approach'


def test_no_grasp_contact_aborts_in_grasp_without_moving_the_base():
    seq, robot, plan = _placed(robot=FakeRobot(grasp_lost=True))
    assert seq.start_from_grasp(plan, robot.observe())[0]
    outputs, result = run(seq, robot)
    assert result.outcome == 'aborted' and result.aborted_in == 'grasp', result
    assert 'grasp sensor' in result.reason
    assert robot.nonzero_commands_after(-1.0) == []
    assert robot.clutch_engaged and not robot.magnet


def test_teleop_during_the_drive_aborts_a_trial_from_the_grasp():
    seq, robot, plan = _placed()
    assert seq.start_from_grasp(plan, robot.observe())[0]
    run(seq, robot, until=lambda out: out.phase is Phase.DRIVE_AWAY)
    robot.teleop_at_s = robot.now_s + 0.2
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and 'teleop took over' in result.reason, result
    assert robot.cmd == (0.0, 0.0) and robot.clutch_engaged and not robot.magnet


@pytest.mark.parametrize('spoil, why', [
    (lambda r: setattr(r, 'e_stop', True), 'e-stop'),
    (lambda r: setattr(r, 'active_source', 'teleop'), 'held by teleop'),
    (lambda r: setattr(r, 'odom_alive', False), 'no fresh /odom'),
    (lambda r: setattr(r, 'pose', r.pose.compose(Pose2D(0.1, 0.0, 0.0))), 'from the pose'),
    (lambda r: setattr(r, 'clutch_engaged', False), 'position unknown'),
    (lambda r: r.joint.update({B3: r.joint[B3] + 0.2}), 'not at the grasp angles'),
])
def test_start_from_grasp_is_refused_when_the_robot_is_not_ready(spoil, why):
    seq, robot, plan = _placed()
    spoil(robot)
    ok, msg = seq.start_from_grasp(plan, robot.observe())
    assert not ok and why in msg, msg
    assert seq.phase is Phase.IDLE and robot.calls == [] and robot.cmd_log == []
