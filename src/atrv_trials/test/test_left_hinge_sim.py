"""door_opener's plan for a left-hinged door against the MuJoCo world (no ROS): the simulator
builds that door mirrored on its own, so it is an independent check of every sign the plan
mirrors (grasp pose, arm joint angles, base motion into the estimate, course-correction turns).

The robot is put where the plan says (door at the odom origin, so odom = the door's frame),
the magnet grasps, the clutches open and the base is driven by its plant; the plan's estimate
from the base motion alone must follow the simulated hinge, and the joints it expects must be
the simulated ones.
"""

import math

import pytest

from atrv_common.profiles import load_object, load_robot_geometry
from atrv_sim.world import (
    CLUTCHED_JOINTS,
    StartPose,
    World,
    grasp_start_pose,
)
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_objects, load_robot

OBJECTS = load_objects()
ROBOT = load_robot()
GEOMETRY = load_robot_geometry()
AT_ORIGIN = Pose2D(0.0, 0.0, 0.0)


def _rad(deg: float | None) -> float | None:
    return None if deg is None else math.radians(deg)


def _plan(name: str, theta3_deg: float | None, gamma_deg: float | None, *,
          speed_mps: float = 1.0, course_correction: bool = False):
    """door_opener's plan with the door's hinge at the odom origin (`None`: auto)."""
    return plan_trial(OBJECTS[name], ROBOT, AT_ORIGIN, _rad(theta3_deg), _rad(gamma_deg),
                      speed_mps=speed_mps, accel_mps2=1.0, course_correction=course_correction)


def _world_at_grasp(name: str, plan) -> World:
    g = plan.grasp_pose
    start = StartPose(g.x_m, g.y_m, g.yaw_rad, plan.arm_targets['base_yaw_joint'],
                      plan.arm_targets['wrist_yaw_joint'])
    return World(GEOMETRY, load_object(name),
                 start=start)


def _grasp_and_free(world: World) -> None:
    world.arm.set_magnet(True)
    world.step(20)
    assert world.arm.grasp_attached()
    for joint in CLUTCHED_JOINTS:
        world.arm.set_pin_retracted(joint, True)
    world.step(150)


def _base_pose(world: World) -> Pose2D:
    snap = world.snapshot()
    return Pose2D(snap['base_x'][0], snap['base_y'][0], snap['base_yaw'][0])


@pytest.mark.parametrize('name', ['human', 'human_left'])
def test_the_plans_grasp_puts_the_magnet_on_the_plate(name):
    plan = _plan(name, None, None)
    world = _world_at_grasp(name, plan)
    gap = world.site_pos('magnet') - world.site_pos('plate')
    assert math.hypot(gap[0], gap[1]) < 1e-3
    assert not world.collisions
    handle_x = world.site_pos('plate')[0]
    assert (handle_x < 0) if name == 'human_left' else (handle_x > 0)


def test_the_simulators_start_pose_takes_the_hinge_relative_angles():
    """sim_world's start_theta3_rad / start_gamma_rad are the paper's angles whatever the
    side (its world mirrors them); door_opener's are the door's own, negated on a left door."""
    plan = _plan('human_left', None, None)
    assert plan.theta3_0_rad < 0 and plan.gamma_rad < 0
    start = grasp_start_pose(GEOMETRY, load_object('human_left'),
                             -plan.theta3_0_rad, -plan.gamma_rad)
    g = plan.grasp_pose
    assert (start.base_x_m, start.base_y_m) == pytest.approx((g.x_m, g.y_m), abs=1e-9)
    assert math.remainder(start.base_yaw_rad - g.yaw_rad, math.tau) == pytest.approx(0, abs=1e-9)
    assert start.base_yaw_joint_rad == pytest.approx(plan.arm_targets['base_yaw_joint'])
    assert start.wrist_yaw_joint_rad == pytest.approx(plan.arm_targets['wrist_yaw_joint'])


def _straight_pull(name: str, plan, speed_mps: float = 0.3) -> list[tuple[float, float]]:
    """(simulated, estimated) opening every 10 ms of a straight pull to the target; asserts
    the estimate's joints are the simulated ones."""
    world = _world_at_grasp(name, plan)
    _grasp_and_free(world)
    v, rows = 0.0, []
    for _ in range(2000):
        est = plan.estimate(_base_pose(world).relative_to(plan.grasp_pose))
        assert est is not None
        snap = world.snapshot()
        for joint in CLUTCHED_JOINTS:
            assert est.joints[joint] == pytest.approx(snap[joint][0], abs=math.radians(1.0))
        rows.append((world.opening(), est.opening))
        if est.opening >= plan.success_target:
            break
        v = min(speed_mps, v + 0.01)
        world.base.drive(v, 0.0)
        world.step(10)
        assert world.arm.grasp_attached()
    return rows


def test_the_estimate_follows_the_simulated_left_door():
    left_plan = _plan('human_left', None, None)
    left = _straight_pull('human_left', left_plan)
    assert left[-1][0] >= left_plan.success_target - math.radians(0.5)
    assert max(abs(sim - est) for sim, est in left) < math.radians(0.5)
    # the right door from the mirrored pose opens the same way
    right = _straight_pull('human', _plan('human', None, None))
    assert len(right) == len(left)
    assert max(abs(a[0] - b[0]) for a, b in zip(left, right)) < math.radians(0.5)


def test_course_correction_opens_the_left_door_turning_clockwise():
    """From theta3(0) -30, gamma -30 deg the straight drive stops short (70.5 deg); the
    corrected one reaches eq. 9 with the base curving the other way than on the right door."""
    plan = _plan('human_left', -30, -30, speed_mps=0.3, course_correction=True)
    assert not plan.predicted_success
    world = _world_at_grasp('human_left', plan)
    _grasp_and_free(world)
    v, path, last = 0.0, 0.0, Pose2D(0.0, 0.0, 0.0)
    for _ in range(2000):
        motion = _base_pose(world).relative_to(plan.grasp_pose)
        path += math.hypot(motion.x_m - last.x_m, motion.y_m - last.y_m)
        last = motion
        est = plan.estimate(motion)
        assert est is not None and abs(est.opening - world.opening()) < math.radians(0.5)
        step = plan.course(motion, path)
        if est.opening >= plan.success_target or step.room_m < 0.1:
            break
        v = min(0.3, v + 0.01)
        world.base.drive(v, max(-1.0, min(1.0, step.curvature_per_m * v)))
        world.step(10)
        assert world.arm.grasp_attached()
    assert world.opening() >= plan.success_target - math.radians(0.5)
    assert motion.yaw_rad < -math.radians(45)
