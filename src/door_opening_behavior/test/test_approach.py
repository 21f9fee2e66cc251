"""The approach on a simulated unicycle with odometry feedback (pure, no ROS): turn-drive-turn
and the smooth path."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from door_opening_behavior.approach import (
    ApproachConfig,
    Pose2D,
    Segment,
    SmoothApproach,
    Stage,
    TurnDriveTurn,
    path_poses,
    path_time_s,
    plan_smooth_path,
    wrap_angle,
)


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


# -- the smooth approach ---------------------------------------------------------------------------
SMOOTH = ApproachConfig(max_speed_mps=1.0, max_accel_mps2=1.0, max_turn_rate_radps=1.0,
                        max_turn_accel_radps2=2.5, position_tolerance_m=0.005,
                        heading_tolerance_rad=0.01)


def lagged_drive(ctrl, pose, *, lag_s=0.15, slip=0.97, dt=0.02, max_s=40.0):
    """A base answering the commands with a first-order lag, covering `slip` of the commanded
    distance and turning (2 - slip) of the commanded angle; the controller sees the true pose.
    Returns the final pose, the last command, the time and the poses on the way."""
    v = w = t = 0.0
    poses = []
    while t < max_s:
        cmd = ctrl.update(pose, dt, moving=abs(v) > 0.01 or abs(w) > 0.02)
        if cmd.finished:
            return pose, cmd, t, poses
        assert abs(cmd.speed_mps) <= ctrl.config.max_speed_mps + 1e-9
        assert abs(cmd.turn_rate_radps) <= ctrl.config.max_turn_rate_radps + 1e-9
        v += (cmd.speed_mps - v) * min(1.0, dt / lag_s)
        w += (cmd.turn_rate_radps - w) * min(1.0, dt / lag_s)
        pose = Pose2D(pose.x_m + v * dt * math.cos(pose.yaw_rad) * slip,
                      pose.y_m + v * dt * math.sin(pose.yaw_rad) * slip,
                      pose.yaw_rad + w * dt * (2.0 - slip))
        poses.append(pose)
        t += dt
    raise AssertionError(f'approach did not finish in {max_s} s (stage {ctrl.stage})')


def test_the_planned_path_ends_on_the_goal_with_a_straight_last_stretch_backing_up():
    goal = Pose2D(1.2, -0.9, math.radians(168.0))
    path = plan_smooth_path(Pose2D(0.0, 0.0, 0.0), goal, SMOOTH)
    end = path[-1].end
    assert end.distance_to(goal) < 1e-6 and abs(wrap_angle(end.yaw_rad - goal.yaw_rad)) < 1e-6
    last = path[-1]
    assert last.direction == -1 and last.curvature_per_m == 0.0
    assert last.length_m == pytest.approx(SMOOTH.final_straight_m)
    # no arc tighter than the configured radius, at most one turn in place (the first step)
    for seg in path:
        assert abs(seg.curvature_per_m) <= 1.0 / SMOOTH.path_radius_m + 1e-9
    assert all(seg.direction != 0 for seg in path[1:])


def test_the_planner_keeps_every_pose_of_the_path_where_clear_allows():
    start, goal = Pose2D(0.0, 0.0, 0.0), Pose2D(1.2, -0.9, math.radians(168.0))
    quickest = plan_smooth_path(start, goal, SMOOTH)
    poses = list(path_poses(quickest, 0.02))
    obstacle = poses[len(poses) // 2]          # something standing on the quickest path

    def clear(pose):
        return pose.distance_to(obstacle) > 0.15

    path = plan_smooth_path(start, goal, SMOOTH, clear)
    assert path is not None and path != quickest
    assert all(clear(p) for p in path_poses(path, 0.01))
    assert path_time_s(path, SMOOTH) >= path_time_s(quickest, SMOOTH)
    # nothing clear at the goal itself: no path
    assert plan_smooth_path(start, goal, SMOOTH, lambda p: p.distance_to(goal) > 0.1) is None


@pytest.mark.parametrize('lag_s', [0.05, 0.15])
def test_the_smooth_approach_reaches_the_goal_within_tolerance_on_a_lagging_slipping_base(lag_s):
    goal = Pose2D(1.2, -0.9, math.radians(168.0))
    path = plan_smooth_path(Pose2D(0.0, 0.0, 0.0), goal, SMOOTH)
    ctrl = SmoothApproach(goal, path, SMOOTH)
    pose, cmd, t, poses = lagged_drive(ctrl, Pose2D(0.0, 0.0, 0.0), lag_s=lag_s)
    assert cmd.stage is Stage.DONE
    assert pose.distance_to(goal) <= SMOOTH.position_tolerance_m
    assert abs(wrap_angle(pose.yaw_rad - goal.yaw_rad)) <= SMOOTH.heading_tolerance_rad
    # it followed the plan: never far from the planned path
    planned = list(path_poses(path, 0.01))
    worst = max(min(p.distance_to(q) for q in planned) for p in poses[::10])
    assert worst < 0.1, worst
    assert t < 1.5 * path_time_s(path, SMOOTH), (t, path_time_s(path, SMOOTH))


def test_a_stop_short_on_the_goal_line_is_nudged_in_along_the_line():
    goal = Pose2D(0.0, 0.0, 0.0)
    short = Pose2D(0.02, 0.001, 0.002)     # backing in, 2 cm short, on the line
    ctrl = SmoothApproach(goal, [Segment(short, -1, 0.0)], SMOOTH)
    cmd = ctrl.update(short, 0.02, moving=False)
    cmd = ctrl.update(short, 0.02, moving=False)
    assert ctrl.replans == 1 and len(ctrl.path) == 1 and ctrl.path[0].direction == -1
    pose, cmd, *_ = lagged_drive(ctrl, short)
    assert cmd.stage is Stage.DONE and pose.distance_to(goal) <= SMOOTH.position_tolerance_m


def test_a_heading_off_at_the_goal_is_turned_out_in_one_go():
    goal = Pose2D(0.0, 0.0, 0.0)
    there = Pose2D(0.001, 0.0, 0.05)
    ctrl = SmoothApproach(goal, [Segment(there, -1, 0.0)], SMOOTH)
    pose, cmd, t, poses = lagged_drive(ctrl, there)
    assert cmd.stage is Stage.DONE
    assert abs(wrap_angle(pose.yaw_rad - goal.yaw_rad)) <= SMOOTH.heading_tolerance_rad
    assert t < 2.0


def test_a_stop_off_the_goal_line_drives_out_and_backs_in_again():
    goal = Pose2D(0.0, 0.0, 0.0)
    off = Pose2D(0.004, 0.008, 0.01)        # 8 mm to the side of the line
    ctrl = SmoothApproach(goal, [Segment(off, -1, 0.0)], SMOOTH, clear=lambda p: p.y_m > -0.05)
    ctrl.update(off, 0.02, moving=False)
    ctrl.update(off, 0.02, moving=False)
    assert ctrl.replans == 1 and ctrl.path[0].direction == 1      # out along the heading first
    pose, cmd, *_ = lagged_drive(ctrl, off)
    assert cmd.stage is Stage.DONE and pose.distance_to(goal) <= SMOOTH.position_tolerance_m
    assert abs(wrap_angle(pose.yaw_rad - goal.yaw_rad)) <= SMOOTH.heading_tolerance_rad


def test_a_base_that_does_not_answer_the_smallest_turn_rate_still_gets_its_heading():
    goal = Pose2D(0.0, 0.0, 0.0)
    there = Pose2D(0.0, 0.0, 0.03)
    ctrl = SmoothApproach(goal, [Segment(there, -1, 0.0)], SMOOTH)
    pose, t = there, 0.0
    while t < 10.0:
        cmd = ctrl.update(pose, 0.02, moving=False)
        if cmd.finished:
            break
        w = cmd.turn_rate_radps if abs(cmd.turn_rate_radps) > 0.12 else 0.0   # stiction
        pose = Pose2D(0.0, 0.0, pose.yaw_rad + w * 0.02)
        t += 0.02
    assert cmd.stage is Stage.DONE and t < 5.0, (cmd.stage, t)


@pytest.mark.parametrize('turn_accel', [1.0, 2.5])
def test_turn_drive_turn_meets_its_heading_tolerance_on_a_lagging_base(turn_accel):
    cfg = ApproachConfig(max_speed_mps=1.0, max_accel_mps2=1.0, max_turn_rate_radps=1.0,
                         max_turn_accel_radps2=turn_accel, position_tolerance_m=0.005,
                         heading_tolerance_rad=0.01)
    goal = Pose2D(0.5, -0.5, 1.6)
    pose, cmd, t, _ = lagged_drive(TurnDriveTurn(goal, cfg), Pose2D(0.0, 0.0, 0.0), lag_s=0.2,
                                   slip=1.0)
    assert cmd.stage is Stage.DONE and t < 15.0, t
