"""door_estimator with the real kinematics, and the sequencer driving a kinematic
door end to end in process: the estimate from base motion alone matches the closed-form
straight-drive prediction, and the planner's pick opens the human door in time."""

import math

import numpy as np
import pytest
from door_opener_fakes import FakeRobot, run, run_plan_from_grasp

from atrv_common.profiles import load_objects
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import (
    DoorEstimator,
    backoff_room_m,
    drive_time_s,
    grasp_arm_angles,
    plan_trial,
    reach_slack_m,
    straight_end_from_grasp,
    unreachable_reason,
)
from door_opening_behavior.kinematics import load_robot, model_for
from door_opening_behavior.sequencer import Sequencer, SequencerConfig

OBJECTS = load_objects()
ROBOT = load_robot()


@pytest.mark.parametrize('name,theta3,gamma', [('human', 0.0, math.radians(60)),
                                               ('cage', math.radians(30), math.radians(30)),
                                               ('drawer', math.radians(30), math.radians(0))])
def test_estimate_follows_the_straight_drive_prediction(name, theta3, gamma):
    model = model_for(OBJECTS[name], ROBOT.arm)
    est = DoorEstimator(model, ROBOT, theta3, gamma)
    pred = model.predict_straight(theta3, gamma)
    assert est.estimate(Pose2D(0, 0, 0)).opening == pytest.approx(0.0, abs=1e-9)
    for s in np.linspace(0.0, pred.travel_m * 0.99, 25):
        expected = model.opening_after(theta3, gamma, float(s))
        got = est.estimate(Pose2D(float(s), 0.0, 0.0))
        assert got is not None
        assert got.opening == pytest.approx(expected[0], abs=1e-6)
        assert got.joints['wrist_yaw_joint'] == pytest.approx(expected[1], abs=1e-6)


def test_estimate_is_none_far_outside_the_workspace():
    model = model_for(OBJECTS['human'], ROBOT.arm)
    est = DoorEstimator(model, ROBOT, 0.0, math.radians(60))
    assert est.estimate(Pose2D(5.0, 0.0, 0.0)) is None


def test_grasp_pose_puts_the_platform_at_the_kinematic_start_pose():
    door = Pose2D(2.0, -1.0, 0.5)
    plan = plan_trial(OBJECTS['human'], ROBOT, door, 0.5, 0.9, speed_mps=1.0, accel_mps2=1.0)
    base_in_door = plan.grasp_pose.relative_to(door)
    px, py, phi = ROBOT.platform_pose(base_in_door.x_m, base_in_door.y_m, base_in_door.yaw_rad)
    x0, y0, phi0 = model_for(OBJECTS['human'], ROBOT.arm).start_pose(0.5, 0.9)
    assert (px, py) == pytest.approx((x0, y0), abs=1e-9)
    assert math.isclose(math.remainder(phi - phi0, 2 * math.pi), 0.0, abs_tol=1e-9)
    assert plan.arm_targets['base_yaw_joint'] == pytest.approx(0.4)
    assert plan.arm_targets['wrist_yaw_joint'] == pytest.approx(0.5)


def test_drive_time_profile():
    # 0.5 m from rest at 1 m/s^2 with room to stop: sqrt(2 * 0.5 / 1) = 1 s.
    assert drive_time_s(0.5, 10.0, 1.0, 1.0)[0] == pytest.approx(1.0, abs=0.03)
    # Braking for an end at 0.6 m starts early (look-ahead + response): 0.3 m is reached,
    # 0.55 m (inside the braking margin) and 0.62 m (past the end) never.
    assert math.isfinite(drive_time_s(0.3, 0.6, 1.0, 1.0)[0])
    assert drive_time_s(0.55, 0.6, 1.0, 1.0)[0] == math.inf
    assert drive_time_s(0.62, 0.6, 1.0, 1.0)[0] == math.inf
    assert drive_time_s(2.0, 1.0, 1.0, 1.0)[0] == math.inf


@pytest.mark.parametrize('name', ['cabinet', 'human', 'cage', 'drawer'])
def test_planner_pick_succeeds_in_process(name):
    plan = plan_trial(OBJECTS[name], ROBOT, Pose2D(0.0, 0.0, 0.0), None, None,
                      speed_mps=1.0, accel_mps2=1.0)
    assert plan.predicted_success, plan.planned_by
    robot = FakeRobot(pose=plan.grasp_pose)
    robot.joint.update({k: v for k, v in plan.arm_targets.items()})
    seq = Sequencer(SequencerConfig())
    seq.setup(robot)
    assert seq.start(plan, robot.observe())[0]
    _, result = run(seq, robot)
    assert result.outcome == 'success', result.reason
    assert result.max_opening >= plan.success_target
    if name == 'human':
        assert result.time_to_success_s <= 2.0


def test_predicted_failure_is_reported_as_failure():
    # gamma = 0 from theta3 = 90 deg: the door barely moves before the arm stretches out.
    plan = plan_trial(OBJECTS['human'], ROBOT, Pose2D(0, 0, 0), math.radians(90), 0.0,
                      speed_mps=1.0, accel_mps2=1.0)
    assert not plan.predicted_success
    robot = FakeRobot(pose=plan.grasp_pose)
    robot.joint.update(plan.arm_targets)
    seq = Sequencer()
    seq.setup(robot)
    seq.start(plan, robot.observe())
    _, result = run(seq, robot)
    assert result.outcome == 'failure' and not result.success
    assert result.max_opening < plan.success_target


@pytest.mark.parametrize('theta3_deg, gamma_deg, why', [
    (0, 90, 'no room in front of the wall'),       # driving along the wall: cannot turn in
    (90, 30, 'overlap the wall'),                  # the base at the grasp is inside the wall
])
def test_plan_refuses_a_start_pose_the_robot_cannot_reach(theta3_deg, gamma_deg, why):
    """Rather than an approach that can only time out against the wall (60 s in the sweep)."""
    with pytest.raises(ValueError, match=why) as info:
        plan_trial(load_objects()['human'], load_robot(), Pose2D(2.0, 0.0, 0.0),
                   math.radians(theta3_deg), math.radians(gamma_deg), speed_mps=1.0,
                   accel_mps2=1.0)
    assert f'theta3_0 {theta3_deg:.1f} deg, gamma {gamma_deg:.1f} deg cannot be reached' in \
        str(info.value)


def test_plan_accepts_the_reachable_edge_pose():
    """theta3_0 90 deg, gamma 0 is tight against the wall but reachable (it ran in the sweep)."""
    plan = plan_trial(load_objects()['human'], load_robot(), Pose2D(2.0, 0.0, 0.0),
                      math.pi / 2, 0.0, speed_mps=1.0, accel_mps2=1.0)
    assert plan.theta3_0_rad == math.pi / 2


def _in_process_trial(theta3_deg: float, gamma_deg: float, course_correction: bool):
    """(plan, robot, outputs, result) of one human-door trial on the fake robot, 0.5 m/s."""
    plan = plan_trial(OBJECTS['human'], ROBOT, Pose2D(1.0, -1.5, 0.0),
                      math.radians(theta3_deg), math.radians(gamma_deg),
                      speed_mps=0.5, accel_mps2=1.0, course_correction=course_correction)
    robot, outputs, result = run_plan_from_grasp(plan, speed_mps=0.5,
                                                 course_correction=course_correction)
    return plan, robot, outputs, result


@pytest.mark.parametrize('theta3_deg, gamma_deg', [(30, 30), (90, 0)])
def test_course_correction_opens_what_the_straight_drive_cannot(theta3_deg, gamma_deg):
    """The paper's future work, in process: from these poses the straight drive stretches the
    arm short of the target; re-planning the heading from the estimate reaches it (the model's
    guarded corrected_drive says so too)."""
    _, _, _, straight = _in_process_trial(theta3_deg, gamma_deg, False)
    assert straight.outcome == 'failure' and 'kinematic limit' in straight.reason, straight
    plan, robot, _, corrected = _in_process_trial(theta3_deg, gamma_deg, True)
    assert corrected.outcome == 'success', corrected.reason
    assert corrected.max_opening >= plan.success_target
    turned = abs(math.remainder(robot.pose.yaw_rad - plan.grasp_pose.yaw_rad, math.tau))
    assert turned > math.radians(5), 'the base curved away from the straight line'
    print(f'theta3 {theta3_deg} gamma {gamma_deg}: straight '
          f'{math.degrees(straight.max_opening):.1f} deg, corrected '
          f'{math.degrees(corrected.max_opening):.1f} deg after '
          f'{corrected.time_to_success_s:.2f} s, turned {math.degrees(turned):.0f} deg')


def test_the_course_answers_for_a_motion_ahead_of_the_estimate_without_moving_it():
    """The drive asks the course from the odometry extrapolated over its age: the course solves
    the door there by continuity from the estimate, leaves the estimate where it was, and brakes
    (no room) where that motion has left the arm's workspace."""
    plan = plan_trial(OBJECTS['human'], ROBOT, Pose2D(0.0, 0.0, 0.0), 0.0, 0.0,
                      speed_mps=0.5, accel_mps2=0.5, course_correction=True)
    est = plan.estimate(Pose2D(0.05, 0.0, 0.0))
    near = plan.course(Pose2D(0.05, 0.0, 0.0), 0.05)
    ahead = plan.course(Pose2D(0.1, 0.0, 0.0), 0.1)
    assert near.room_m > ahead.room_m > 0.0
    assert plan.estimate(Pose2D(0.05, 0.0, 0.0)).opening == pytest.approx(est.opening)
    lost = plan.course(Pose2D(3.0, 0.0, 0.0), 3.0)
    assert lost.room_m == 0.0 and lost.speed_limit_mps == 0.0
    assert 'workspace' in lost.limit


@pytest.mark.parametrize('theta3_deg, gamma_deg', [
    (t3, g) for t3 in (0, 30, 60, 90) for g in (0, 30, 60, 90)
    if unreachable_reason(model_for(OBJECTS['human'], ROBOT.arm), ROBOT, math.radians(t3),
                          math.radians(g)) is None])
def test_course_correction_never_pushes_the_door_past_shut(theta3_deg, gamma_deg):
    """The base's turn swings the arm mount sideways; from the folded grasps (60/0, 90/0) the
    first turns the corrector used to pick solved only with the door closing past its frame
    (estimate -0.5 and -7.9 deg). The real door cannot follow: the full stack broke the magnet
    away 0.007 m into the drive. So the estimate never goes below shut."""
    _, _, outputs, result = _in_process_trial(theta3_deg, gamma_deg, True)
    lowest = min(out.opening for _, out in outputs if out.opening is not None)
    assert lowest >= -1e-6, f'estimate {math.degrees(lowest):.3f} deg ({result.outcome})'


@pytest.mark.parametrize('name,theta3_deg,gamma_deg', [('human', 30, 30), ('human', 60, 0),
                                                       ('cabinet', 0, 30)])
def test_straight_end_from_the_real_grasp(name, theta3_deg, gamma_deg):
    """At the planned grasp the end is the prediction's; from a base a few millimetres off, the
    re-aimed arm's wrist is held where the magnet put it, and the end is where the platform gets
    out of that wrist's reach: a + the wrist's distance from the hinge."""
    model = model_for(OBJECTS[name], ROBOT.arm)
    theta3, gamma = math.radians(theta3_deg), math.radians(gamma_deg)
    pred = model.predict_straight(theta3, gamma)
    px, py, phi = model.start_pose(theta3, gamma)
    planned = Pose2D(*ROBOT.base_pose(px, py, phi))
    assert straight_end_from_grasp(model, ROBOT, theta3, gamma, planned, 0.26) == \
        pytest.approx(pred.travel_m, abs=1e-9)
    for dx, dy, dyaw in ((0.005, 0.0, 0.0), (0.0, -0.004, 0.0), (0.0, 0.0, 0.01)):
        base = Pose2D(planned.x_m + dx, planned.y_m + dy, planned.yaw_rad + dyaw)
        end = straight_end_from_grasp(model, ROBOT, theta3, gamma, base, 0.26)
        assert end != pytest.approx(pred.travel_m, abs=1e-4)
        assert abs(end - pred.travel_m) < 0.05
        theta3_real, _theta4, tilt = grasp_arm_angles(model, ROBOT, base,
                                                      (theta3, gamma - theta3), 0.26)
        qx, qy, heading = ROBOT.platform_pose(base.x_m, base.y_m, base.yaw_rad)
        wrist = (qx + ROBOT.arm.arm_m * math.sin(theta3_real + tilt),
                 qy - ROBOT.arm.arm_m * math.cos(theta3_real + tilt))
        reach = math.hypot(*wrist) + ROBOT.arm.arm_m
        at_end = (qx - end * math.sin(heading), qy + end * math.cos(heading))
        assert math.hypot(*at_end) == pytest.approx(reach, abs=1e-4)


HUMAN = model_for(OBJECTS['human'], ROBOT.arm)
HALF_LENGTH = ROBOT.footprint_length_m / 2


@pytest.mark.parametrize('base,opening,wanted,room', [
    # facing the wall from 1 m: its front may come to 5 cm of it
    (Pose2D(2.0, 1.0, -math.pi / 2), 0.0, 0.5, 1.0 - HALF_LENGTH - 0.05),
    # facing away from the wall: all of it
    (Pose2D(2.0, 0.6, math.pi / 2), 0.0, 0.5, 0.5),
    # already closer than the clearance and facing the wall: not a millimetre
    (Pose2D(2.0, HALF_LENGTH + 0.02, -math.pi / 2), 0.0, 0.5, 0.0),
    # the leaf open 90 deg (along +Y from the hinge) ahead of the base's front
    (Pose2D(0.8, 0.8, math.pi), math.pi / 2, 0.5, 0.8 - HALF_LENGTH - 0.05),
    # the same leaf beside the base, not in its way
    (Pose2D(0.8, 0.8, 0.0), math.pi / 2, 0.5, 0.5),
])
def test_backoff_room_keeps_the_base_clear_of_the_wall_and_the_leaf(base, opening, wanted,
                                                                    room):
    got = backoff_room_m(HUMAN, ROBOT, base, opening, wanted, OBJECTS['human'].leaf_width_m)
    assert got == pytest.approx(room, abs=0.006)


@pytest.mark.parametrize('name,theta3_deg,gamma_deg', [('human', 31, 79), ('human', 0, 60),
                                                       ('human_left', 30, 60)])
def test_the_planned_drive_leaves_room_to_back_off_where_it_ends(name, theta3_deg, gamma_deg):
    """After the straight drive of a start pose the planner can pick (and the sweep's), the
    base drives on along its heading away from the handle: the back-off is not shortened."""
    plan = plan_trial(OBJECTS[name], ROBOT, Pose2D(1.0, -1.5, 0.0), math.radians(theta3_deg),
                      math.radians(gamma_deg), speed_mps=1.0, accel_mps2=1.0)
    end = Pose2D(plan.straight_end_m, 0.0, 0.0)
    opening = None
    for s in np.linspace(0.0, plan.straight_end_m, 200):
        est = plan.estimate(Pose2D(float(s), 0.0, 0.0))
        opening = est.opening if est is not None else opening
    assert plan.backoff_room(end, opening, 0.15) == pytest.approx(0.15)


def test_a_stretched_arm_is_planned_bent_so_an_approach_a_few_mm_long_still_reaches():
    """theta3_0 0 holds the plate at the arm's full reach: an approach that stops 6 mm further
    out (the cage's 0/30 on the full stack) leaves it beyond the magnet's 5 mm pull-in. Planned
    8 mm inside the reach instead (23 deg of wrist, on the side that opens further), the same
    miss still reaches; a pose already bent is left as asked, and so is 0 with the slack off."""
    origin, kw = Pose2D(0.0, 0.0, 0.0), dict(speed_mps=1.0, accel_mps2=0.5)
    for name, sign in (('cage', 1.0), ('human', 1.0), ('human_left', -1.0)):
        asked = plan_trial(OBJECTS[name], ROBOT, origin, 0.0, sign * math.radians(30), **kw)
        bent = plan_trial(OBJECTS[name], ROBOT, origin, 0.0, sign * math.radians(30),
                          min_reach_slack_m=0.008, **kw)
        assert asked.asked_theta3_0_rad is None and asked.theta3_0_rad == 0.0
        assert bent.asked_theta3_0_rad == 0.0 and 'asked, planned at' in bent.planned_by
        assert reach_slack_m(ROBOT, bent.theta3_0_rad) == pytest.approx(0.008)
        assert math.copysign(1.0, bent.theta3_0_rad) == sign      # the side that opens further
        assert bent.predicted_max_opening > asked.predicted_max_opening
        if name == 'cage':
            model = model_for(OBJECTS[name], ROBOT.arm)
            for plan, reaches in ((asked, False), (bent, True)):
                g = plan.grasp_pose              # the door at the odom origin: its own frame
                miss = Pose2D(g.x_m, g.y_m + 0.006, g.yaw_rad)   # 6 mm further from the wall
                near = (plan.theta3_0_rad, plan.gamma_rad - plan.theta3_0_rad)
                assert (grasp_arm_angles(model, ROBOT, miss, near, 0.26) is not None) is reaches
    kept = plan_trial(OBJECTS['human'], ROBOT, origin, math.radians(30), math.radians(30),
                      min_reach_slack_m=0.008, **kw)
    assert kept.theta3_0_rad == math.radians(30) and kept.asked_theta3_0_rad is None


@pytest.mark.parametrize('theta3_deg, gamma_deg, speed, corrected, why', [
    (31, 79, 1.0, False, 'that is predicted to reach the target'),   # the demo's pose
    (30, 60, 0.3, False, 'that is predicted to reach the target'),
    (30, 60, 1.0, True, 'predicted to open 130.5 deg against 103.2 deg straight'),  # too late
    (30, 30, 0.3, True, 'predicted to open 130.1 deg against 70.5 deg straight'),
    (0, 0, 0.3, False, 'course-corrected drive is predicted to open 34.1 deg against 38.2')])
def test_auto_course_corrects_only_a_pose_whose_straight_drive_falls_short_and_it_beats(
        theta3_deg, gamma_deg, speed, corrected, why):
    """course_correction None (door_opener's auto): from the demo's pose, which the straight
    drive opens to 130 deg, the full stack's corrected drive turned toward the larger prediction,
    into the leaf's sweep, and broke the magnet away 0.47 m in (its guarded model there: 40.5
    deg). So a pose is corrected only where the straight drive is not predicted to reach the
    target in time, and the guarded model opens further; the sequencer drives what the plan
    says."""
    plan = plan_trial(OBJECTS['human'], ROBOT, Pose2D(1.0, -1.5, 0.0), math.radians(theta3_deg),
                      math.radians(gamma_deg), speed_mps=speed, accel_mps2=1.0,
                      course_correction=None)
    assert (plan.course is not None) is corrected
    assert why in plan.planned_by
    seq = Sequencer(SequencerConfig(drive_speed_mps=speed, course_correction=None))
    robot = FakeRobot()
    seq.setup(robot)
    ok, msg = seq.start(plan, robot.observe())
    assert ok, msg
    assert type(seq.trial.strategy).__name__ == ('CourseCorrection' if corrected
                                                 else 'StraightLine')


def test_forced_course_correction_still_refuses_a_plan_without_a_course_model():
    plan = plan_trial(OBJECTS['human'], ROBOT, Pose2D(1.0, -1.5, 0.0), math.radians(31),
                      math.radians(79), speed_mps=1.0, accel_mps2=1.0, course_correction=None)
    seq = Sequencer(SequencerConfig(course_correction=True))
    robot = FakeRobot()
    seq.setup(robot)
    ok, msg = seq.start(plan, robot.observe())
    assert not ok and 'no course model' in msg
