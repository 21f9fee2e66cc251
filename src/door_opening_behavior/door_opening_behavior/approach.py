"""Skid-steer approach: turn in place, drive straight, turn in place, closed on odometry.

A skid-steer base cannot move sideways, so the only honest way to reach a pose is to point at
it, drive there, and turn to the final heading. Each stage runs on the measured pose (odometry
feedback), not on dead reckoning of our own commands: the drive stage steers back onto the line
and the final check re-plans when the base ended off target. Speeds follow a trapezoid with the
configured acceleration, so the controller can stop at the goal without overshooting.

Pure: no ROS, no clock; the caller passes the pose and the tick length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from door_opening_behavior.braking import ramp, stopping_speed_mps


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position (m) and heading (rad, CCW from +X) in some frame."""

    x_m: float
    y_m: float
    yaw_rad: float

    def compose(self, other: Pose2D) -> Pose2D:
        """`other` (expressed in this pose's frame) mapped to this pose's parent frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return Pose2D(self.x_m + c * other.x_m - s * other.y_m,
                      self.y_m + s * other.x_m + c * other.y_m,
                      wrap_angle(self.yaw_rad + other.yaw_rad))

    def inverse(self) -> Pose2D:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return Pose2D(-c * self.x_m - s * self.y_m, s * self.x_m - c * self.y_m,
                      wrap_angle(-self.yaw_rad))

    def relative_to(self, origin: Pose2D) -> Pose2D:
        """This pose expressed in the frame of `origin` (both given in the same parent frame)."""
        return origin.inverse().compose(self)

    def distance_to(self, other: Pose2D) -> float:
        return math.hypot(other.x_m - self.x_m, other.y_m - self.y_m)


def wrap_angle(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class ApproachConfig:
    max_speed_mps: float = 0.3
    max_accel_mps2: float = 0.5
    max_turn_rate_radps: float = 0.6
    max_turn_accel_radps2: float = 1.0
    position_tolerance_m: float = 0.02
    heading_tolerance_rad: float = math.radians(1.0)
    # Below these the base may not move at all (rFLEX dead band); the profile never asks less.
    min_speed_mps: float = 0.02
    min_turn_rate_radps: float = 0.05
    # Odometry feedback on the drive stage: steer toward the line.
    heading_gain_per_s: float = 2.0
    cross_track_gain_rad_per_m: float = 1.5
    # Leaving the line by more than this during the drive restarts with a turn.
    max_cross_track_m: float = 0.10
    allow_reverse: bool = True
    max_replans: int = 3
    # Braking is planned at this fraction of max_accel, with this much response lag of the base
    # (command -> bridge -> controller -> wheels), so the drive ends on the goal, not past it.
    brake_fraction: float = 0.5
    response_lag_s: float = 0.2
    # The goal counts as reached only with the base at rest (pose change per second below these).
    rest_speed_mps: float = 0.005
    rest_turn_rate_radps: float = 0.01
    # ApproachPath without an explicit pre-goal: the last `standoff_m` into the goal is a
    # straight drive along the goal's heading.
    standoff_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ('max_speed_mps', 'max_accel_mps2', 'max_turn_rate_radps',
                     'max_turn_accel_radps2', 'position_tolerance_m', 'heading_tolerance_rad'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'ApproachConfig.{name} must be finite and > 0, got {value}')


class Stage(StrEnum):
    TURN_TO_PATH = 'turn_to_path'
    DRIVE = 'drive'
    TURN_TO_GOAL = 'turn_to_goal'
    WAYPOINT = 'waypoint'
    DONE = 'done'
    FAILED = 'failed'


@dataclass(frozen=True)
class DriveCommand:
    speed_mps: float
    turn_rate_radps: float
    stage: Stage

    @property
    def finished(self) -> bool:
        return self.stage in (Stage.DONE, Stage.FAILED)


def _stopping_profile(remaining: float, v_max: float, accel: float, v_min: float,
                      lag_s: float = 0.0) -> float:
    """Largest speed (>= v_min) from which `accel` still stops within `remaining`, counting
    `lag_s` of travel at that speed before the base starts to slow down."""
    return max(v_min, min(v_max, stopping_speed_mps(remaining, accel, lag_s)))


class TurnDriveTurn:
    """Drive a skid-steer base from wherever it is to `goal` (same frame as the poses given)."""

    def __init__(self, goal: Pose2D, config: ApproachConfig | None = None) -> None:
        self.goal = goal
        self.config = config or ApproachConfig()
        self.stage = Stage.TURN_TO_PATH
        self.replans = 0
        self.failure = ''
        self._v = 0.0
        self._w = 0.0
        self._direction = 1.0
        self._path_origin: Pose2D | None = None
        self._last_pose: Pose2D | None = None
        self._path_heading = 0.0

    # -- planning --------------------------------------------------------------------------
    def _plan(self, pose: Pose2D) -> None:
        cfg = self.config
        self._path_origin = pose
        if pose.distance_to(self.goal) <= cfg.position_tolerance_m:
            self.stage = Stage.TURN_TO_GOAL
            return
        bearing = math.atan2(self.goal.y_m - pose.y_m, self.goal.x_m - pose.x_m)
        self._direction = 1.0
        if cfg.allow_reverse:
            # Backing up is as good as driving forward for a skid-steer; pick the shorter turn,
            # counting the final turn to the goal heading too.
            fwd = abs(wrap_angle(bearing - pose.yaw_rad)) + abs(wrap_angle(self.goal.yaw_rad
                                                                           - bearing))
            rev_heading = wrap_angle(bearing + math.pi)
            rev = abs(wrap_angle(rev_heading - pose.yaw_rad)) + abs(
                wrap_angle(self.goal.yaw_rad - rev_heading))
            if rev < fwd:
                self._direction = -1.0
        self._path_heading = bearing if self._direction > 0 else wrap_angle(bearing + math.pi)
        self.stage = Stage.TURN_TO_PATH

    def _replan(self, pose: Pose2D, why: str) -> None:
        self.replans += 1
        if self.replans > self.config.max_replans:
            self.stage = Stage.FAILED
            self.failure = f'approach gave up after {self.config.max_replans} re-plans ({why})'
            return
        self._plan(pose)

    # -- control ---------------------------------------------------------------------------
    def _turn_toward(self, heading_err: float, dt_s: float) -> float:
        cfg = self.config
        mag = _stopping_profile(abs(heading_err), cfg.max_turn_rate_radps,
                                cfg.max_turn_accel_radps2, cfg.min_turn_rate_radps)
        return ramp(self._w, math.copysign(mag, heading_err), cfg.max_turn_accel_radps2 * dt_s)

    def update(self, pose: Pose2D, dt_s: float, moving: bool | None = None) -> DriveCommand:
        """One control step from the measured pose; `dt_s` is the time since the last call;
        `moving`: whether the base is still in motion (from its odometry twist; None = judge
        from the pose change since the last call)."""
        cfg = self.config
        dt_s = max(0.0, dt_s)
        if moving is None and self._last_pose is not None and dt_s > 0.0:
            moving = (self._last_pose.distance_to(pose) > cfg.rest_speed_mps * dt_s
                      or abs(wrap_angle(pose.yaw_rad - self._last_pose.yaw_rad))
                      > cfg.rest_turn_rate_radps * dt_s)
        moving = bool(moving)
        self._last_pose = pose
        if self._path_origin is None:
            self._plan(pose)
        if self.stage is Stage.TURN_TO_PATH:
            err = wrap_angle(self._path_heading - pose.yaw_rad)
            if abs(err) <= cfg.heading_tolerance_rad:
                self.stage = Stage.DRIVE
            else:
                self._v = ramp(self._v, 0.0, cfg.max_accel_mps2 * dt_s)
                self._w = self._turn_toward(err, dt_s)
                return DriveCommand(self._v, self._w, self.stage)
        if self.stage is Stage.DRIVE:
            # Travel direction: the base heading, or its opposite when backing up.
            ux = self._direction * math.cos(self._path_heading)
            uy = self._direction * math.sin(self._path_heading)
            dx, dy = self.goal.x_m - pose.x_m, self.goal.y_m - pose.y_m
            along = dx * ux + dy * uy          # remaining distance along the path
            cross = -dx * uy + dy * ux         # goal's offset left of the travel direction
            if along <= cfg.position_tolerance_m:
                self.stage = Stage.TURN_TO_GOAL
            elif abs(cross) > cfg.max_cross_track_m:
                self._v, self._w = 0.0, 0.0
                self._replan(pose, f'{abs(cross):.3f} m off the line')
                return DriveCommand(0.0, 0.0, self.stage)
            else:
                speed = _stopping_profile(along, cfg.max_speed_mps,
                                          cfg.max_accel_mps2 * cfg.brake_fraction,
                                          cfg.min_speed_mps, cfg.response_lag_s)
                v_target = self._direction * speed
                heading_err = wrap_angle(self._path_heading - pose.yaw_rad)
                # Steer back onto the line to the goal. Turning CCW turns the travel direction
                # CCW whether the base drives forward or backs up, so no sign flip in reverse.
                w_target = (cfg.heading_gain_per_s * heading_err
                            + cfg.cross_track_gain_rad_per_m * cross
                            * min(1.0, speed / max(cfg.max_speed_mps, 1e-9)))
                w_target = max(-cfg.max_turn_rate_radps, min(cfg.max_turn_rate_radps, w_target))
                self._v = ramp(self._v, v_target, cfg.max_accel_mps2 * dt_s)
                self._w = ramp(self._w, w_target, cfg.max_turn_accel_radps2 * dt_s)
                return DriveCommand(self._v, self._w, self.stage)
        if self.stage is Stage.TURN_TO_GOAL:
            err = wrap_angle(self.goal.yaw_rad - pose.yaw_rad)
            if abs(err) <= cfg.heading_tolerance_rad and moving:
                # Heading is right but the base is still coasting: wait for rest, then judge.
                self._v, self._w = 0.0, 0.0
                return DriveCommand(0.0, 0.0, self.stage)
            if pose.distance_to(self.goal) > 2.0 * cfg.position_tolerance_m and not moving:
                self._v, self._w = 0.0, 0.0
                self._replan(pose, f'{pose.distance_to(self.goal):.3f} m from the goal')
                return DriveCommand(0.0, 0.0, self.stage)
            if abs(err) <= cfg.heading_tolerance_rad:
                self.stage = Stage.DONE
            else:
                self._v = ramp(self._v, 0.0, cfg.max_accel_mps2 * dt_s)
                self._w = self._turn_toward(err, dt_s)
                return DriveCommand(self._v, self._w, self.stage)
        self._v, self._w = 0.0, 0.0
        return DriveCommand(0.0, 0.0, self.stage)


class ApproachPath:
    """Two legs: turn-drive-turn to a pre-grasp pose in front of the goal on the goal's own line
    (`pre_goal`, default `standoff_m` ahead along the goal's heading), a stop there
    (`Stage.WAYPOINT`: the caller readies the arm, then calls `proceed()`), and a straight
    drive along that line into the goal. So all turning happens away from the door, and the
    last stretch moves the robot (the rear-mounted arm first) straight toward the handle.
    Same `update()` interface as TurnDriveTurn."""

    def __init__(self, goal: Pose2D, config: ApproachConfig | None = None,
                 pre_goal: Pose2D | None = None) -> None:
        self.goal = goal
        self.config = config or ApproachConfig()
        self.pre_goal = pre_goal if pre_goal is not None else goal.compose(
            Pose2D(self.config.standoff_m, 0.0, 0.0))
        self._legs: list[TurnDriveTurn] | None = None
        self._leg = 0
        self._at_waypoint = False

    def _on_final_line(self, pose: Pose2D) -> bool:
        rel = pose.relative_to(self.goal)
        reach = self.pre_goal.relative_to(self.goal).x_m
        cfg = self.config
        return (abs(rel.y_m) <= cfg.position_tolerance_m
                and -cfg.position_tolerance_m <= rel.x_m <= reach + cfg.position_tolerance_m
                and abs(rel.yaw_rad) <= cfg.heading_tolerance_rad)

    @property
    def stage(self) -> Stage:
        if self._legs is None:
            return Stage.TURN_TO_PATH
        if self._at_waypoint:
            return Stage.WAYPOINT
        return self._legs[self._leg].stage

    @property
    def failure(self) -> str:
        return '' if self._legs is None else self._legs[self._leg].failure

    def proceed(self) -> None:
        """Leave the pre-grasp waypoint for the goal."""
        if self._at_waypoint:
            self._at_waypoint = False
            if self._leg < len(self._legs) - 1:
                self._leg += 1

    def update(self, pose: Pose2D, dt_s: float, moving: bool | None = None) -> DriveCommand:
        if self._legs is None:
            goals = [self.goal]
            if self.pre_goal.distance_to(self.goal) > self.config.position_tolerance_m \
                    and not self._on_final_line(pose):
                goals.insert(0, self.pre_goal)
            self._legs = [TurnDriveTurn(g, self.config) for g in goals]
            self._at_waypoint = len(goals) == 1   # already on the line: ready the arm here
        if self._at_waypoint:
            return DriveCommand(0.0, 0.0, Stage.WAYPOINT)
        cmd = self._legs[self._leg].update(pose, dt_s, moving)
        if cmd.stage is Stage.DONE and self._leg < len(self._legs) - 1:
            self._at_waypoint = True
            return DriveCommand(0.0, 0.0, Stage.WAYPOINT)
        return cmd
