"""Skid-steer approach to a goal pose, closed on odometry.

A skid-steer base cannot move sideways. Two ways to reach a pose are here:
- `SmoothApproach` (the trial's): one path planned from the start pose, a turn in place to a
  chosen heading, then Dubins segments (arc, straight, arc of a bounded radius, driven forward
  or backing up) onto the goal's line and a straight last stretch along it into the goal. The
  path is followed at the speed, turn rate and acceleration limits (slower only where an arc's
  curvature needs it and while braking into the goal), steering on the measured pose.
- `TurnDriveTurn` / `ApproachPath`: point at the goal, drive there, turn to its heading.
Each runs on the measured pose (odometry feedback), not on dead reckoning of our own commands,
and re-plans from where the base stopped when it ended off target.

Pure: no ROS, no clock; the caller passes the pose and the tick length.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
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
    # SmoothApproach: the tightest arc (m), the straight last stretch along the goal's line (m),
    # the headings tried for the first turn in place (every `start_heading_step_rad`), the
    # speed floor of the braking into the goal, and the path sampling for planning and tracking.
    path_radius_m: float = 0.7
    final_straight_m: float = 0.3
    start_heading_step_rad: float = math.radians(5.0)
    path_sample_m: float = 0.01
    # Tracking: steer to a heading atan(lateral_gain * lateral error) back onto the path.
    lateral_gain_per_m: float = 4.0
    path_heading_gain_per_s: float = 3.0
    # Intermediate turns in place end this close to the path's heading (the tracker takes up
    # the rest); a cusp counts as reached this close.
    path_heading_tolerance_rad: float = math.radians(2.0)
    cusp_tolerance_m: float = 0.02
    transition_heading_rad: float = 0.1
    # the feed-forward curvature is the path's this long ahead (the base's turn rate lags)
    curvature_lookahead_s: float = 0.3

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


def _turn_profile(remaining_rad: float, cfg: ApproachConfig) -> float:
    """Turn rate from which the base still stops within `remaining_rad`, counting its response
    lag (a turn braked without it overshoots by the lag times the rate, and a tolerance
    smaller than that is never met)."""
    return _stopping_profile(remaining_rad, cfg.max_turn_rate_radps,
                             cfg.max_turn_accel_radps2 * cfg.brake_fraction,
                             cfg.min_turn_rate_radps, cfg.response_lag_s)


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
        mag = _turn_profile(abs(heading_err), cfg)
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


# -- the smooth approach ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Segment:
    """One piece of a path from `start`: a turn in place by `turn_rad` (`direction` 0), or a
    drive of `length_m` forward (`direction` 1) or backing up (-1) with the heading turning by
    `curvature_per_m` (CCW positive) per metre driven."""

    start: Pose2D
    direction: int
    length_m: float = 0.0
    curvature_per_m: float = 0.0
    turn_rad: float = 0.0

    def pose_at(self, s_m: float) -> Pose2D:
        """The pose `s_m` into a drive (clamped to the segment); a turn's end for a turn."""
        if self.direction == 0:
            return Pose2D(self.start.x_m, self.start.y_m,
                          wrap_angle(self.start.yaw_rad + self.turn_rad))
        s = min(max(s_m, 0.0), self.length_m)
        k = self.curvature_per_m
        travel0 = self.start.yaw_rad + (math.pi if self.direction < 0 else 0.0)
        if abs(k) < 1e-9:
            dx, dy = s * math.cos(travel0), s * math.sin(travel0)
        else:
            dx = (math.sin(travel0 + k * s) - math.sin(travel0)) / k
            dy = -(math.cos(travel0 + k * s) - math.cos(travel0)) / k
        return Pose2D(self.start.x_m + dx, self.start.y_m + dy,
                      wrap_angle(self.start.yaw_rad + k * s))

    @property
    def end(self) -> Pose2D:
        return self.pose_at(self.length_m)


def _mod2pi(angle_rad: float) -> float:
    return angle_rad % (2.0 * math.pi)


def _dubins_words(x0: float, y0: float, h0: float, x1: float, y1: float, h1: float,
                  radius_m: float) -> list[list[tuple[float, float]]]:
    """The four arc-straight-arc Dubins paths (LSL, RSR, LSR, RSL) of a forward car from
    (x0, y0, heading h0) to (x1, y1, h1), each as [(length_m, curvature_per_m)] * 3."""
    r, k = radius_m, 1.0 / radius_m
    out = []

    def centre(x, y, h, side):   # side +1: left (CCW) circle, -1: right
        return x - side * r * math.sin(h), y + side * r * math.cos(h)

    for a, b in ((1, 1), (-1, -1), (1, -1), (-1, 1)):
        c0, c1 = centre(x0, y0, h0, a), centre(x1, y1, h1, b)
        dx, dy = c1[0] - c0[0], c1[1] - c0[1]
        dist = math.hypot(dx, dy)
        theta_c = math.atan2(dy, dx)
        if a == b:
            straight, theta = dist, theta_c
        else:
            if dist < 2.0 * r:
                continue
            straight = math.sqrt(max(0.0, dist * dist - 4.0 * r * r))
            theta = theta_c + a * math.atan2(2.0 * r, straight)
        first = _mod2pi(a * (theta - h0))
        last = _mod2pi(b * (h1 - theta))
        out.append([(r * first, a * k), (straight, 0.0), (r * last, b * k)])
    return out


def _turn_time_s(angle_rad: float, cfg: ApproachConfig) -> float:
    a = abs(angle_rad)
    if a < 1e-9:
        return 0.0
    w, alpha = cfg.max_turn_rate_radps, cfg.max_turn_accel_radps2
    if a < w * w / alpha:
        return 2.0 * math.sqrt(a / alpha)
    return a / w + w / alpha


def path_time_s(path: list[Segment], cfg: ApproachConfig) -> float:
    """A quick estimate of the time to drive `path` (for ranking candidates): turns at the turn
    rate limit, drives at the speed or the arc's turn rate limit, a start and a stop for every
    run of drives in one direction."""
    total, last_dir = 0.0, 0
    for seg in path:
        if seg.direction == 0:
            total += _turn_time_s(seg.turn_rad, cfg)
            last_dir = 0
            continue
        if seg.length_m <= 1e-9:
            continue
        v = cfg.max_speed_mps
        if abs(seg.curvature_per_m) > 1e-9:
            v = min(v, cfg.max_turn_rate_radps / abs(seg.curvature_per_m))
        total += seg.length_m / v
        if seg.direction != last_dir:
            total += cfg.max_speed_mps / cfg.max_accel_mps2 * (1.0 + 1.0 / cfg.brake_fraction)
        last_dir = seg.direction
    return total


def path_poses(path: list[Segment], step_m: float, step_rad: float = 0.1):
    """Poses along the path, every `step_m` of a drive and `step_rad` of a turn."""
    for seg in path:
        if seg.direction == 0:
            n = max(1, int(math.ceil(abs(seg.turn_rad) / step_rad)))
            for i in range(n + 1):
                yield Pose2D(seg.start.x_m, seg.start.y_m,
                             wrap_angle(seg.start.yaw_rad + seg.turn_rad * i / n))
        else:
            n = max(1, int(math.ceil(seg.length_m / step_m)))
            for i in range(n + 1):
                yield seg.pose_at(seg.length_m * i / n)


def plan_smooth_path(start: Pose2D, goal: Pose2D, config: ApproachConfig | None = None,
                     clear: Callable[[Pose2D], bool] | None = None,
                     final_direction: int = -1, max_candidates: int = 60
                     ) -> list[Segment] | None:
    """The quickest path (by `path_time_s`) from `start` to `goal` of the form: a turn in place
    to one of the tried headings, Dubins arc-straight-arc driven forward or backing up to the
    start of the last stretch, a straight `final_straight_m` into the goal along its heading
    (`final_direction` -1: backing up, the rear first). `clear(pose)`: whether the base may be
    at a pose (every pose along the path is checked); None if none of the `max_candidates`
    quickest is clear."""
    cfg = config or ApproachConfig()
    lead = goal.compose(Pose2D(-final_direction * cfg.final_straight_m, 0.0, 0.0))
    final = Segment(lead, final_direction, cfg.final_straight_m)
    n = max(1, int(round(2.0 * math.pi / cfg.start_heading_step_rad)))
    candidates: list[tuple[float, list[Segment]]] = []
    for i in range(n):
        turn = wrap_angle(2.0 * math.pi * i / n)
        heading = wrap_angle(start.yaw_rad + turn)
        for direction in (1, -1):
            flip = math.pi if direction < 0 else 0.0
            for word in _dubins_words(start.x_m, start.y_m, heading + flip, lead.x_m, lead.y_m,
                                      goal.yaw_rad + flip, cfg.path_radius_m):
                path = [Segment(start, 0, turn_rad=turn)] if abs(turn) > 1e-9 else []
                pose = Pose2D(start.x_m, start.y_m, heading)
                for length, curvature in word:
                    if length > 1e-6:
                        path.append(Segment(pose, direction, length, curvature))
                        pose = path[-1].end
                if pose.distance_to(lead) > 1e-3 or \
                        abs(wrap_angle(pose.yaw_rad - lead.yaw_rad)) > 1e-3:
                    continue              # not a solution (numerically degenerate word)
                path.append(final)
                candidates.append((path_time_s(path, cfg), path))
    candidates.sort(key=lambda c: c[0])
    if clear is not None and not (clear(goal) and clear(lead)):
        return None
    for _, path in candidates[:max_candidates]:
        if clear is None or all(clear(p) for p in path_poses(path, 0.02)):
            return path
    return None


@dataclass
class _Run:
    """Consecutive drives in one direction, sampled for tracking: s, pose, curvature, and the
    top speed there (the arcs' turn rate limit, reached and left at the acceleration limit;
    braking into the run's end is the tracker's)."""

    direction: int
    s: list[float] = field(default_factory=list)
    poses: list[Pose2D] = field(default_factory=list)
    curvature: list[float] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        return self.s[-1] if self.s else 0.0


def _sample_run(segments: list[Segment], cfg: ApproachConfig) -> _Run:
    run = _Run(segments[0].direction)
    offset = 0.0
    for seg in segments:
        n = max(1, int(math.ceil(seg.length_m / cfg.path_sample_m)))
        for i in range(0 if not run.s else 1, n + 1):
            s = seg.length_m * i / n
            run.s.append(offset + s)
            run.poses.append(seg.pose_at(s))
            run.curvature.append(seg.curvature_per_m)
        offset += seg.length_m
    limit = []
    for k in run.curvature:
        v = cfg.max_speed_mps
        if abs(k) > 1e-9:
            v = min(v, cfg.max_turn_rate_radps / abs(k))
        limit.append(v)
    # where the curvature changes the turn rate must follow at its acceleration limit: slow
    # down so that the heading lags the path by no more than `transition_heading_rad` there
    for i in range(1, len(limit)):
        jump = abs(run.curvature[i] - run.curvature[i - 1])
        if jump > 1e-9:
            v = math.sqrt(2.0 * cfg.max_turn_accel_radps2 * cfg.transition_heading_rad) / jump
            limit[i - 1] = min(limit[i - 1], v)
            limit[i] = min(limit[i], v)
    # the limits may not be left faster than the acceleration allows
    for i in range(1, len(limit)):
        ds = run.s[i] - run.s[i - 1]
        limit[i] = min(limit[i], math.sqrt(limit[i - 1] ** 2 + 2 * cfg.max_accel_mps2 * ds))
    for i in range(len(limit) - 2, -1, -1):
        ds = run.s[i + 1] - run.s[i]
        limit[i] = min(limit[i], math.sqrt(limit[i + 1] ** 2 + 2 * cfg.max_accel_mps2 * ds))
    run.speed = limit
    return run


class SmoothApproach:
    """Follow a `plan_smooth_path` path into `goal` on the measured pose; same `update()`
    interface as TurnDriveTurn. A turn in place runs to within `path_heading_tolerance_rad`; a
    run of drives tracks the sampled path (feed-forward curvature, steering onto the path)
    at its speed profile and ends at rest at its end. At the goal, a heading still off is
    turned in place; a position still off re-plans from there (`max_replans`)."""

    def __init__(self, goal: Pose2D, path: list[Segment], config: ApproachConfig | None = None,
                 clear: Callable[[Pose2D], bool] | None = None) -> None:
        self.goal = goal
        self.config = config or ApproachConfig()
        self.clear = clear
        self.path = path
        self.replans = 0
        self.failure = ''
        self.stage = Stage.TURN_TO_PATH
        self._v = 0.0
        self._w = 0.0
        self._boost = 0.0            # extra turn rate of the heading fix at the goal
        self._last_err = 0.0
        self._last_pose: Pose2D | None = None
        self._load(path)

    def _load(self, path: list[Segment]) -> None:
        """Split the path into steps: turns in place, and runs of drives in one direction."""
        self._steps: list[Segment | _Run] = []
        group: list[Segment] = []
        for seg in path:
            if seg.direction != 0 and group and group[0].direction == seg.direction:
                group.append(seg)
                continue
            if group:
                self._steps.append(group)
                group = []
            if seg.direction == 0:
                self._steps.append(seg)
            else:
                group = [seg]
        if group:
            self._steps.append(group)
        self._steps = [_sample_run(st, self.config) if isinstance(st, list) else st
                       for st in self._steps]
        self._step = 0
        self._index = 0
        self._ending = False

    def _moving(self, pose: Pose2D, dt_s: float, moving: bool | None) -> bool:
        cfg = self.config
        if moving is None and self._last_pose is not None and dt_s > 0.0:
            moving = (self._last_pose.distance_to(pose) > cfg.rest_speed_mps * dt_s
                      or abs(wrap_angle(pose.yaw_rad - self._last_pose.yaw_rad))
                      > cfg.rest_turn_rate_radps * dt_s)
        self._last_pose = pose
        return bool(moving)

    def _stop(self) -> DriveCommand:
        self._v, self._w = 0.0, 0.0
        return DriveCommand(0.0, 0.0, self.stage)

    def update(self, pose: Pose2D, dt_s: float, moving: bool | None = None) -> DriveCommand:
        cfg = self.config
        dt_s = max(0.0, dt_s)
        moving = self._moving(pose, dt_s, moving)
        if self.stage in (Stage.DONE, Stage.FAILED):
            return self._stop()
        if self._step >= len(self._steps):
            return self._at_goal(pose, moving, dt_s)
        step = self._steps[self._step]
        if isinstance(step, Segment):
            self.stage = Stage.TURN_TO_PATH
            err = wrap_angle(step.pose_at(0.0).yaw_rad - pose.yaw_rad)
            if abs(err) <= cfg.path_heading_tolerance_rad:
                self._next_step()
                return self.update(pose, 0.0, moving)
            self._v = ramp(self._v, 0.0, cfg.max_accel_mps2 * dt_s)
            self._w = self._turn_rate_toward(err, dt_s)
            return DriveCommand(self._v, self._w, self.stage)
        return self._track(step, pose, moving, dt_s)

    def _next_step(self) -> None:
        self._step += 1
        self._index = 0
        self._ending = False

    def _turn_rate_toward(self, err: float, dt_s: float) -> float:
        cfg = self.config
        mag = _turn_profile(abs(err), cfg)
        return ramp(self._w, math.copysign(mag, err), cfg.max_turn_accel_radps2 * dt_s)

    def _track(self, run: _Run, pose: Pose2D, moving: bool, dt_s: float) -> DriveCommand:
        cfg = self.config
        self.stage = Stage.DRIVE
        final = not any(isinstance(st, _Run) for st in self._steps[self._step + 1:])
        if self._ending:
            if moving:
                self._v = ramp(self._v, 0.0, cfg.max_accel_mps2 * dt_s)
                self._w = ramp(self._w, 0.0, cfg.max_turn_accel_radps2 * dt_s)
                return DriveCommand(self._v, self._w, self.stage)
            self._next_step()
            return self.update(pose, 0.0, moving)
        # nearest sample ahead of the last one (the path never doubles back within a run)
        lo, hi = self._index, min(len(run.s), self._index + int(0.5 / cfg.path_sample_m) + 2)
        best = min(range(lo, hi), key=lambda i: run.poses[i].distance_to(pose))
        self._index = best
        ref = run.poses[best]
        travel = ref.yaw_rad + (math.pi if run.direction < 0 else 0.0)
        ux, uy = math.cos(travel), math.sin(travel)
        dx, dy = pose.x_m - ref.x_m, pose.y_m - ref.y_m
        lateral = -uy * dx + ux * dy             # left of the travel direction
        ahead = ux * dx + uy * dy
        remaining = run.length_m - run.s[best] - ahead
        # stop where the base, still answering the last commands, coasts to the end
        stop_at = (min(0.4 * cfg.position_tolerance_m, 0.002) if final
                   else cfg.cusp_tolerance_m) + 0.5 * abs(self._v) * cfg.response_lag_s
        if remaining <= stop_at:
            self._ending = True
            return self._track(run, pose, moving, dt_s)
        heading_err = wrap_angle(pose.yaw_rad - ref.yaw_rad)
        speed = _stopping_profile(remaining, run.speed[best], cfg.max_accel_mps2
                                  * (cfg.brake_fraction if final else 1.0),
                                  cfg.min_speed_mps, cfg.response_lag_s)
        speed *= max(0.25, 1.0 - abs(heading_err) / 0.5)
        speed = max(speed, cfg.min_speed_mps)
        self._v = ramp(self._v, run.direction * speed, cfg.max_accel_mps2 * dt_s)
        u = abs(self._v)
        ahead_i = min(len(run.s) - 1, best + int(u * cfg.curvature_lookahead_s
                                                 / cfg.path_sample_m))
        curvature = sum(run.curvature[best:ahead_i + 1]) / (ahead_i + 1 - best)
        wanted = math.atan(cfg.lateral_gain_per_m * lateral)
        w = curvature * u - cfg.path_heading_gain_per_s * (heading_err + wanted)
        w = max(-cfg.max_turn_rate_radps, min(cfg.max_turn_rate_radps, w))
        self._w = ramp(self._w, w, cfg.max_turn_accel_radps2 * dt_s)
        return DriveCommand(self._v, self._w, self.stage)

    def _nudge(self, pose: Pose2D) -> list[Segment] | None:
        """On the goal's line (within the position tolerance sideways and the path's heading
        tolerance) but short of the goal or past it: a straight drive along the line onto it."""
        cfg = self.config
        rel = pose.relative_to(self.goal)
        if abs(rel.y_m) > cfg.position_tolerance_m or \
                abs(rel.yaw_rad) > cfg.path_heading_tolerance_rad or \
                abs(rel.x_m) > cfg.final_straight_m:
            return None
        return [Segment(pose, -1 if rel.x_m > 0 else 1, abs(rel.x_m))]

    def _back_in_again(self, pose: Pose2D) -> list[Segment] | None:
        """Near the goal but off its line: drive out `final_straight_m` along the heading, turn
        in place toward the goal, drive straight in and turn to its heading (clear permitting).
        A Dubins re-plan would loop around; this stays on the last stretch."""
        cfg = self.config
        rel = pose.relative_to(self.goal)
        if math.hypot(rel.x_m, rel.y_m) > cfg.final_straight_m / 2 or \
                abs(rel.yaw_rad) > math.radians(20.0):
            return None
        out = Segment(pose, 1, cfg.final_straight_m)
        lead = out.end
        back = wrap_angle(math.atan2(self.goal.y_m - lead.y_m, self.goal.x_m - lead.x_m)
                          + math.pi)
        turn_in = Segment(lead, 0, turn_rad=wrap_angle(back - lead.yaw_rad))
        drive_in = Segment(turn_in.end, -1, lead.distance_to(self.goal))
        turn_goal = Segment(drive_in.end, 0,
                            turn_rad=wrap_angle(self.goal.yaw_rad - back))
        path = [out, turn_in, drive_in, turn_goal]
        # Where the base stands now is not judged (it may already be inside the margin it
        # was to keep); driving out along the heading leads it back the way it came in.
        ahead = [out.pose_at(s) for s in (0.05, out.length_m / 2)]
        if self.clear is not None and not all(
                self.clear(p) for p in ahead + list(path_poses(path[1:], 0.02))):
            return None
        return path

    def _at_goal(self, pose: Pose2D, moving: bool, dt_s: float) -> DriveCommand:
        """Judged at rest: a position off re-plans; a heading off turns in place, without
        waiting for rest again until the heading is within tolerance."""
        cfg = self.config
        err = wrap_angle(self.goal.yaw_rad - pose.yaw_rad)
        turning = self.stage is Stage.TURN_TO_GOAL and self._w != 0.0
        self.stage = Stage.TURN_TO_GOAL
        if turning and abs(err) > cfg.heading_tolerance_rad:
            # a base that does not answer the smallest turn rate (tyre friction) gets more,
            # growing while the heading error stays, back to none when the error turns round
            if err * self._last_err <= 0.0:
                self._boost = 0.0
            self._boost += cfg.min_turn_rate_radps * dt_s
            self._last_err = err
            self._w = self._turn_rate_toward(err, dt_s)
            self._w = math.copysign(max(abs(self._w), min(cfg.max_turn_rate_radps,
                                                          cfg.min_turn_rate_radps
                                                          + self._boost)), err)
            return DriveCommand(0.0, self._w, self.stage)
        self._boost, self._last_err = 0.0, 0.0
        if moving:
            return self._stop()
        off_m = pose.distance_to(self.goal)
        if off_m > cfg.position_tolerance_m:
            self.replans += 1
            if self.replans > cfg.max_replans:
                self.stage = Stage.FAILED
                self.failure = (f'approach gave up after {cfg.max_replans} re-plans '
                                f'({off_m:.3f} m from the goal)')
                return self._stop()
            path = (self._nudge(pose) or self._back_in_again(pose)
                    or plan_smooth_path(pose, self.goal, cfg, self.clear))
            if path is None:
                self.stage = Stage.FAILED
                self.failure = f'no clear path from {off_m:.3f} m off the goal'
                return self._stop()
            self.path = path
            self._load(path)
            return self._stop()
        if abs(err) <= cfg.heading_tolerance_rad:
            self.stage = Stage.DONE
            return self._stop()
        self._v = 0.0
        self._w = self._turn_rate_toward(err, dt_s)
        return DriveCommand(0.0, self._w, self.stage)
