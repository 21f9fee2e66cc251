"""How the base drives away from the grasp: the DriveStrategy interface and its registry.

The drive_away phase measures the motion since the grasp, asks the plan's kinematics for the
estimate, watches for a breakaway and owns the braking; a strategy decides the rest: the top
speed, the turn rate, and when the drive must begin braking to stop inside the arm's
workspace. One instance drives one trial. A new strategy is a subclass registered under a
name (`register_drive_strategy`), chosen with `SequencerConfig.drive_strategy`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

from door_opening_behavior.approach import Pose2D
from door_opening_behavior.braking import ramp
from door_opening_behavior.load import follow_speed_mps
from door_opening_behavior.trial_types import CourseStep, DoorEstimate, SequencerConfig, TrialPlan


class DriveStrategy(ABC):
    def __init__(self, plan: TrialPlan, config: SequencerConfig) -> None:
        self.plan = plan
        self.config = config

    @classmethod
    def refuses(cls, plan: TrialPlan) -> str | None:
        """Why this strategy cannot drive `plan` (the trial is then not started), or None."""
        return None

    def top_speed_mps(self) -> float:
        cfg = self.config
        return min(cfg.drive_speed_mps, self.plan.drive_speed_mps or cfg.drive_speed_mps)

    @abstractmethod
    def update(self, motion: Pose2D, path_m: float, estimate: DoorEstimate | None,
               odom_age_s: float = 0.0) -> None:
        """Called on every drive_away tick, right after the plan's estimate for `motion` (base
        motion since the grasp, in the base frame at the grasp; `path_m` driven so far),
        `odom_age_s` after that odometry arrived."""

    def start(self, grasp_pose: Pose2D) -> None:  # noqa: B027 (optional hook)
        """Called as the drive begins, with base_link in odom where the base really grasped."""

    def room_m(self, motion: Pose2D, path_m: float) -> float | None:
        """Travel left to the workspace limit along the drive, for a speed planned from it
        (`Braking.approach_speed_mps`); None: this strategy only says when to brake
        (`limit_reason`)."""
        return None

    @abstractmethod
    def limit_reason(self, motion: Pose2D, path_m: float, margin_m: float) -> str | None:
        """Why the drive must begin braking now, `margin_m` being the travel a stop from the
        current speed still takes (with `room_m`, the stop's margin short of the limit); None
        while there is room."""

    @abstractmethod
    def turn_rate_radps(self, speed_mps: float, dt_s: float = 0.0) -> float:
        """The turn rate (CCW positive) to command with `speed_mps`, `dt_s` after the last
        (0: not ramped from it)."""


class StraightLine(DriveStrategy):
    """The paper's drive: straight ahead until the plan's straight-drive workspace ends."""

    def __init__(self, plan: TrialPlan, config: SequencerConfig) -> None:
        super().__init__(plan, config)
        self._end_m = plan.straight_end_m

    def update(self, motion: Pose2D, path_m: float, estimate: DoorEstimate | None,
               odom_age_s: float = 0.0) -> None:
        pass

    def start(self, grasp_pose: Pose2D) -> None:
        if self.plan.straight_end_at is not None:
            self._end_m = self.plan.straight_end_at(grasp_pose)

    def room_m(self, motion: Pose2D, path_m: float) -> float | None:
        return None if self._end_m is None else self._end_m - motion.x_m

    def limit_reason(self, motion: Pose2D, path_m: float, margin_m: float) -> str | None:
        room = self.room_m(motion, path_m)
        if (self.plan.travel_ok(motion.x_m + margin_m) if room is None
                else room > margin_m):
            return None
        why = f' ({self.plan.limit_reason})' if self.plan.limit_reason else ''
        if room is not None and self._end_m != self.plan.straight_end_m:
            why += f', {self._end_m:.3f} m from the grasp the base took'
        return (f'kinematic limit{why}: braking {path_m:.3f} m into the drive to stay inside '
                'the arm workspace')

    def turn_rate_radps(self, speed_mps: float, dt_s: float = 0.0) -> float:
        return 0.0


class CourseCorrection(StraightLine):
    """Re-plans the heading from the estimate on every tick (the plan's course model), plans
    the speed from the room the chosen heading leaves before the arm's workspace ends (as the
    straight drive does from its own end) and keeps it under the speed the handle's load
    allows; where the kinematics has no solution it falls back to the straight line's rules.

    It steers from where the base is by now, not from where the odometry last saw it: the
    motion extrapolated by the commanded speed and turn rate over the odometry's age. Where the
    chosen curvature at the top speed would turn faster than `course_max_turn_rate_radps`, the
    drive slows until it does not (the turn the corrector planned is the one the base drives).
    The turn rate ramps toward the chosen one no faster than the handle's load allows where the
    base is (`CourseStep.turn_accel_limit_radps2`): where the arm line passes close to the hinge,
    a turn flipped at the base's own ramp swings the mount sideways hard enough to tear the grasp
    off, and a late odometry flips it more often.
    """

    def __init__(self, plan: TrialPlan, config: SequencerConfig) -> None:
        super().__init__(plan, config)
        self._step: CourseStep | None = None
        self._motion = Pose2D(0.0, 0.0, 0.0)
        self._commanded = (0.0, 0.0)         # speed (m/s) and turn rate (rad/s) last commanded
        self._ahead_m = 0.0                  # how far the step was chosen ahead of the odometry

    @classmethod
    def refuses(cls, plan: TrialPlan) -> str | None:
        if plan.course is None:
            return 'course correction is on but the plan has no course model'
        return None

    def update(self, motion: Pose2D, path_m: float, estimate: DoorEstimate | None,
               odom_age_s: float = 0.0) -> None:
        if estimate is None:
            self._step, self._motion, self._ahead_m = None, motion, 0.0
            return
        age = max(0.0, odom_age_s) if math.isfinite(odom_age_s) else 0.0
        speed, rate = self._commanded
        ahead = extrapolated(motion, speed, rate, age)
        self._step = self.plan.course(ahead, path_m + speed * age)
        self._motion = motion
        self._ahead_m = math.hypot(ahead.x_m - motion.x_m, ahead.y_m - motion.y_m)

    def top_speed_mps(self) -> float:
        top = super().top_speed_mps()
        if self._step is None:
            return top
        follow = follow_speed_mps(self._step.curvature_per_m,
                                  self.config.course_max_turn_rate_radps)
        return min(top, self._step.speed_limit_mps,
                   max(follow, self.config.settled_speed_mps))

    def room_m(self, motion: Pose2D, path_m: float) -> float | None:
        """The chosen heading's room, less the way from the odometry's motion to `motion`
        (where the base may be by now: on late odometry the drive does not steer on blind
        into the arm's reach) beyond the way the step was already chosen ahead of it."""
        if self._step is None:
            return None
        way = math.hypot(motion.x_m - self._motion.x_m, motion.y_m - self._motion.y_m)
        return self._step.room_m - max(0.0, way - self._ahead_m)

    def limit_reason(self, motion: Pose2D, path_m: float, margin_m: float) -> str | None:
        step = self._step
        if step is None:
            return super().limit_reason(motion, path_m, margin_m)
        if self.room_m(motion, path_m) <= margin_m:
            return (f'kinematic limit ({step.limit}): braking {path_m:.3f} m into the corrected '
                    'drive to stay inside the arm workspace')
        return None

    def turn_rate_radps(self, speed_mps: float, dt_s: float = 0.0) -> float:
        rate = 0.0
        if self._step is not None and speed_mps > 0.0:
            limit = self.config.course_max_turn_rate_radps
            rate = max(-limit, min(limit, self._step.curvature_per_m * speed_mps))
        if self._step is not None and dt_s > 0.0:
            rate = ramp(self._commanded[1], rate, self._step.turn_accel_limit_radps2 * dt_s)
        self._commanded = (max(0.0, speed_mps), rate)
        return rate


def extrapolated(motion: Pose2D, speed_mps: float, turn_rate_radps: float,
                 age_s: float) -> Pose2D:
    """`motion` carried on for `age_s` on the arc of `speed_mps` and `turn_rate_radps`."""
    if age_s <= 0.0 or (speed_mps == 0.0 and turn_rate_radps == 0.0):
        return motion
    turn = turn_rate_radps * age_s
    half = 0.5 * turn
    chord = speed_mps * age_s * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
    direction = motion.yaw_rad + half
    return Pose2D(motion.x_m + chord * math.cos(direction),
                  motion.y_m + chord * math.sin(direction), motion.yaw_rad + turn)


DRIVE_STRATEGIES: dict[str, type[DriveStrategy]] = {}


def register_drive_strategy(name: str, strategy: type[DriveStrategy]) -> None:
    if name in DRIVE_STRATEGIES:
        raise ValueError(f'drive strategy {name!r} is already registered')
    DRIVE_STRATEGIES[name] = strategy


register_drive_strategy('straight', StraightLine)
register_drive_strategy('course_correction', CourseCorrection)


def drive_strategy_name(config: SequencerConfig, plan: TrialPlan | None = None) -> str:
    """The name of the strategy a trial of `plan` drives with: `config.drive_strategy`, else
    picked by `course_correction` (True, False; None: course correction where the planner gave
    the plan a course model)."""
    if config.drive_strategy:
        return config.drive_strategy
    course = config.course_correction
    if course is None:
        course = plan is not None and plan.course is not None
    return 'course_correction' if course else 'straight'


def drive_strategy_for(config: SequencerConfig, plan: TrialPlan | None = None
                       ) -> type[DriveStrategy]:
    """The strategy `drive_strategy_name` names."""
    name = drive_strategy_name(config, plan)
    try:
        return DRIVE_STRATEGIES[name]
    except KeyError:
        raise ValueError(f'unknown drive strategy {name!r} (registered: '
                         f'{", ".join(sorted(DRIVE_STRATEGIES))})') from None
