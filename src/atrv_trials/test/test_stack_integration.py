"""The ROS-free pieces the full-stack integration added: one derivation of the parts' shared
settings, the magnet re-aim from the reached base pose, and the two-leg approach."""

from __future__ import annotations

import math

import pytest

from atrv_common.config_files import config_file
from atrv_common.params import ParameterError
from atrv_common.profiles import load_objects
from atrv_trials.trial_stack import _ros_value, sim_spawn_pose, stack_parameters
from door_opening_behavior.approach import ApproachConfig, ApproachPath, Pose2D, Stage
from door_opening_behavior.door_estimator import grasp_arm_angles, plan_trial
from door_opening_behavior.kinematics import load_robot, model_for

SIM = config_file('sim.yaml')


def test_sim_spawn_is_the_odom_origin_seen_from_the_door():
    door = Pose2D(1.0, -1.5, 0.3)
    spawn = sim_spawn_pose(door)
    # the robot at the spawn pose (door frame), mapped back through the door pose, is at the
    # odom origin facing +x
    odom = door.compose(spawn)
    assert odom.x_m == pytest.approx(0.0, abs=1e-12) and odom.y_m == pytest.approx(0.0,
                                                                                   abs=1e-12)
    assert odom.yaw_rad == pytest.approx(0.0, abs=1e-12)


def test_stack_parameters_derive_sim_world_and_devices_from_door_opener(tmp_path):
    p = stack_parameters(SIM, {'door_opener': {'object_profile': 'cage', 'gamma': 0.5}},
                         tmp_path / 'dev')
    world = p['sim_world']
    assert world['object'] == 'cage' and world['start_mode'] == 'pose'
    assert (world['start_x_m'], world['start_y_m'], world['start_yaw_rad']) == \
        pytest.approx((-1.0, 1.5, 0.0))          # sim.yaml: door at (1.0, -1.5, 0) in odom
    assert world['doors_file'] == p['door_opener']['doors_file'] == \
        str(config_file('doors.yaml').resolve())
    assert p['base_bridge']['port'] == str(tmp_path / 'dev' / 'rflex')
    assert p['arm_driver']['can_channel'] == str(tmp_path / 'dev' / 'can0')
    assert p['arm_driver']['firmata_port'] == str(tmp_path / 'dev' / 'firmata')
    assert p['door_opener']['gamma'] == '0.5'      # a string parameter: number or 'auto'
    assert _ros_value('0.5') == "'0.5'" and _ros_value('auto') == 'auto'


def test_stack_parameters_reject_guessed_names_and_a_clamped_drive(tmp_path):
    with pytest.raises(ParameterError, match="'gamma_rad'"):
        stack_parameters(SIM, {'door_opener': {'gamma_rad': 0.5}}, tmp_path)
    with pytest.raises(ValueError, match='max_speed_mps'):
        stack_parameters(SIM, {'base_bridge': {'max_speed_mps': 0.5}}, tmp_path)


def _magnet(model, robot, base: Pose2D, theta3: float, theta4: float) -> tuple[float, float]:
    px, py, phi = robot.platform_pose(base.x_m, base.y_m, base.yaw_rad)
    t13 = phi - theta4
    wx, wy = px + model.arm.arm_m * math.sin(t13), py - model.arm.arm_m * math.cos(t13)
    hand = t13 - theta3
    return wx + model.arm.hand_m * math.sin(hand), wy - model.arm.hand_m * math.cos(hand)


@pytest.mark.parametrize('offset', [(0.0, 0.0, 0.0), (0.004, -0.003, 0.008),
                                    (-0.01, 0.005, -0.01)])
def test_grasp_arm_angles_put_the_magnet_on_the_plate(offset):
    robot = load_robot()
    model = model_for(load_objects()['human'], robot.arm)
    t3, g = math.radians(33.0), math.radians(78.0)
    nominal = Pose2D(*robot.base_pose(*model.start_pose(t3, g)))
    base = nominal.compose(Pose2D(*offset))
    theta3, theta4, tilt = grasp_arm_angles(model, robot, base, (t3, g - t3), 0.26)
    mx, my = _magnet(model, robot, base, theta3, theta4)
    assert math.hypot(mx - model.radius_m, my - model.knob_m) < 1e-6
    if offset == (0.0, 0.0, 0.0):
        assert (theta3, theta4, tilt) == pytest.approx((t3, g - t3, 0.0), abs=1e-9)
    # far off: out of reach, no angles
    assert grasp_arm_angles(model, robot, nominal.compose(Pose2D(0.2, 0.0, 0.0)),
                            (t3, g - t3), 0.26) is None


def test_plan_pre_grasp_is_on_the_grasp_line_in_front_of_it():
    robot = load_robot()
    profile = load_objects()['human']
    plan = plan_trial(profile, robot, Pose2D(1.0, -1.5, 0.0), None, None, speed_mps=1.0,
                      accel_mps2=1.0)
    rel = plan.pre_grasp_pose.relative_to(plan.grasp_pose)
    assert rel.x_m >= 0.5 and abs(rel.y_m) < 1e-9 and abs(rel.yaw_rad) < 1e-9


def _drive(path: ApproachPath, pose: Pose2D, lag_s: float = 0.15, dt: float = 0.02,
           max_s: float = 120.0):
    """A first-order base following the commands; returns (pose, stages seen)."""
    v = w = 0.0
    seen = []
    t = 0.0
    while t < max_s:
        moving = abs(v) > 0.01 or abs(w) > 0.02
        cmd = path.update(pose, dt, moving=moving)
        if not seen or seen[-1] != cmd.stage:
            seen.append(cmd.stage)
        if cmd.stage is Stage.WAYPOINT and not moving:
            path.proceed()
        if cmd.finished and not moving:
            return pose, seen
        alpha = dt / lag_s
        v += (cmd.speed_mps - v) * alpha
        w += (cmd.turn_rate_radps - w) * alpha
        pose = pose.compose(Pose2D(v * dt, 0.0, w * dt))
        t += dt
    raise AssertionError(f'approach did not finish: {seen}')


def test_approach_path_stops_at_the_waypoint_then_backs_straight_into_the_goal():
    goal = Pose2D(0.18, 0.61, 2.88)
    cfg = ApproachConfig(max_speed_mps=0.4, position_tolerance_m=0.005,
                         heading_tolerance_rad=0.01)
    path = ApproachPath(goal, cfg, pre_goal=goal.compose(Pose2D(1.0, 0.0, 0.0)))
    pose, seen = _drive(path, Pose2D(-1.0, 1.5, 0.0))
    assert Stage.WAYPOINT in seen and seen[-1] is Stage.DONE, seen
    assert pose.distance_to(goal) <= 2 * cfg.position_tolerance_m, pose
    assert abs(pose.relative_to(goal).yaw_rad) <= cfg.heading_tolerance_rad
