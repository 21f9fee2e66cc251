"""Turn-drive-turn approach on a simulated unicycle with odometry feedback (pure, no ROS)."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from door_opening_behavior.approach import ApproachConfig, Pose2D, Stage, TurnDriveTurn, wrap_angle


def drive(ctrl, pose, *, dt=0.02, max_s=60.0, drift_radps=0.0, slip=1.0):
    """Integrate the commands; `slip` < 1 makes the base cover less ground than commanded."""
    t, peak_v, peak_w = 0.0, 0.0, 0.0
    prev_v = 0.0
    max_dv = 0.0
    while t < max_s:
        cmd = ctrl.update(pose, dt)
        if cmd.finished:
            return pose, cmd, t, peak_v, peak_w, max_dv
        peak_v, peak_w = max(peak_v, abs(cmd.speed_mps)), max(peak_w, abs(cmd.turn_rate_radps))
        max_dv = max(max_dv, abs(cmd.speed_mps - prev_v) / dt)
        prev_v = cmd.speed_mps
        v = cmd.speed_mps * slip
        yaw = pose.yaw_rad + (cmd.turn_rate_radps + drift_radps * abs(cmd.speed_mps)) * dt
        pose = Pose2D(pose.x_m + v * dt * math.cos(pose.yaw_rad),
                      pose.y_m + v * dt * math.sin(pose.yaw_rad), yaw)
        t += dt
    raise AssertionError(f'approach did not finish in {max_s} s (stage {ctrl.stage})')


def test_reaches_goal_within_tolerance_and_limits():
    cfg = ApproachConfig(max_speed_mps=0.4, max_accel_mps2=0.5)
    goal = Pose2D(2.0, 1.0, math.radians(120))
    pose, cmd, t, peak_v, peak_w, max_dv = drive(TurnDriveTurn(goal, cfg), Pose2D(0, 0, 0))
    assert cmd.stage is Stage.DONE
    assert pose.distance_to(goal) <= 2 * cfg.position_tolerance_m
    assert abs(wrap_angle(pose.yaw_rad - goal.yaw_rad)) <= cfg.heading_tolerance_rad
    assert peak_v <= 0.4 + 1e-9 and peak_w <= cfg.max_turn_rate_radps + 1e-9
    assert max_dv <= 0.5 + 1e-6


def test_backs_up_when_the_goal_is_behind():
    goal = Pose2D(-1.0, 0.0, 0.0)
    ctrl = TurnDriveTurn(goal)
    cmd = None
    pose = Pose2D(0, 0, 0)
    for _ in range(20):
        cmd = ctrl.update(pose, 0.02)
    assert cmd.stage is Stage.DRIVE and cmd.speed_mps < 0
    pose, cmd, *_ = drive(ctrl, pose)
    assert cmd.stage is Stage.DONE and pose.distance_to(goal) < 0.04


def test_odometry_feedback_corrects_a_drifting_base():
    goal = Pose2D(3.0, 0.0, 0.0)
    pose, cmd, *_ = drive(TurnDriveTurn(goal), Pose2D(0, 0, 0), drift_radps=0.2, slip=0.9)
    assert cmd.stage is Stage.DONE and pose.distance_to(goal) <= 0.04


def test_gives_up_after_replans_when_the_base_cannot_follow():
    ctrl = TurnDriveTurn(Pose2D(3.0, 0.0, 0.0), ApproachConfig(max_replans=2))
    pose, cmd, *_ = drive(ctrl, Pose2D(0, 0, 0), drift_radps=3.0)
    assert cmd.stage is Stage.FAILED and 're-plans' in ctrl.failure


def test_already_there_only_turns():
    ctrl = TurnDriveTurn(Pose2D(0.0, 0.0, 1.0))
    cmd = ctrl.update(Pose2D(0.005, 0.0, 0.0), 0.02)
    assert cmd.stage is Stage.TURN_TO_GOAL and cmd.speed_mps == 0.0 and cmd.turn_rate_radps > 0


def test_rejects_bad_config():
    with pytest.raises(ValueError):
        ApproachConfig(max_speed_mps=float('nan'))


def test_pose_algebra():
    a, b = Pose2D(1.0, 2.0, 0.7), Pose2D(-0.3, 0.4, -1.2)
    c = a.compose(b).relative_to(a)
    assert (c.x_m, c.y_m, c.yaw_rad) == pytest.approx((b.x_m, b.y_m, b.yaw_rad), abs=1e-12)


@given(x=st.floats(-3, 3), y=st.floats(-3, 3), yaw=st.floats(-math.pi, math.pi),
       gyaw=st.floats(-math.pi, math.pi))
def test_any_start_reaches_any_goal(x, y, yaw, gyaw):
    goal = Pose2D(0.5, -0.5, gyaw)
    pose, cmd, *_ = drive(TurnDriveTurn(goal), Pose2D(x, y, yaw), max_s=120)
    assert cmd.stage is Stage.DONE
    assert pose.distance_to(goal) <= 0.04
    assert abs(wrap_angle(pose.yaw_rad - gyaw)) <= math.radians(1.0) + 1e-9
