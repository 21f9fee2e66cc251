"""The sequencer's plain data: what it observes, what it is given, what it reports, and the
robot it talks to. ROS-free; the door_opener node maps messages onto these.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

from door_opening_behavior.approach import ApproachConfig, Pose2D
from door_opening_behavior.grasp_search import SearchConfig
from door_opening_behavior.input_watch import HEALTHY, InputHealth

# /base/active_source values that mean someone else holds the base ('bumper': a bridge that
# stops and latches on a bumper contact)
HELD_BY_OTHERS = ('teleop', 'joystick', 'e_stop', 'bumper')


class Phase(StrEnum):
    IDLE = 'idle'
    APPROACH = 'approach'
    POSITION_ARM = 'position_arm'
    GRASP = 'grasp'
    DISENGAGE = 'disengage'
    DRIVE_AWAY = 'drive_away'
    RELEASE = 'release'
    REENGAGE = 'reengage'
    DONE = 'done'
    ABORTED = 'aborted'


# The back-off after the release stays this short: the plan checks it only against the object
# standing where it was released and the wall.
MAX_BACKOFF_M = 0.5

# Phases in which the sequencer owns the base (publishes /cmd_vel, expects source `autonomy`).
HOLDS_BASE = (Phase.APPROACH, Phase.POSITION_ARM, Phase.GRASP, Phase.DISENGAGE,
              Phase.DRIVE_AWAY)
MOVES_BASE = (Phase.APPROACH, Phase.DRIVE_AWAY)
ACTIVE = HOLDS_BASE + (Phase.RELEASE, Phase.REENGAGE)


@dataclass(frozen=True)
class OdomSample:
    pose: Pose2D              # base_link in the odom frame
    speed_mps: float
    turn_rate_radps: float
    received_s: float


@dataclass(frozen=True)
class Observation:
    """The latest of everything the node heard, as of `now_s` (node clock, seconds)."""

    now_s: float
    odom: OdomSample | None = None
    joints: Mapping[str, float] | None = None     # NaN = unknown (clutch open)
    clutch_engaged: bool | None = None
    active_source: str | None = None
    e_stop: bool | None = None
    grasp_attached: bool | None = None            # contact sensor; None: no sensor / not heard
    health: InputHealth = HEALTHY                 # the inputs' liveness (input_watch.py)

    @property
    def odom_age_s(self) -> float:
        """How old the latest odometry is (inf: none yet)."""
        return math.inf if self.odom is None else self.now_s - self.odom.received_s

    def odom_fresh(self, timeout_s: float) -> bool:
        return self.odom_age_s <= timeout_s


def known(angle_rad: float | None) -> bool:
    """A joint angle the driver reported (it reports NaN while a clutch is open)."""
    return angle_rad is not None and math.isfinite(angle_rad)


class Request(Protocol):
    """An asynchronous service call in flight."""

    def done(self) -> bool: ...

    def result(self) -> tuple[bool, str]: ...


class RobotInterface(Protocol):
    def drive(self, speed_mps: float, turn_rate_radps: float) -> None: ...

    def move_arm(self, positions_rad: Mapping[str, float], duration_s: float) -> None: ...

    def set_clutch_engaged(self, engaged: bool) -> Request: ...

    def set_gripper_attached(self, attached: bool) -> Request: ...

    def halt_arm(self) -> Request: ...


@dataclass(frozen=True)
class DoorEstimate:
    opening: float                       # rad for doors, m for drawers
    joints: Mapping[str, float] = field(default_factory=dict)   # expected arm joint angles


@dataclass(frozen=True)
class CourseStep:
    """Course correction's next move, re-planned from the current estimate."""

    curvature_per_m: float     # turn rate per speed (CCW positive) onto the chosen heading
    room_m: float              # travel left on that heading before the drive must stop
    limit: str                 # what ends it there
    speed_limit_mps: float = math.inf   # the fastest the handle's load allows here
    # the fastest the turn rate may change here, for the same load (rad/s^2)
    turn_accel_limit_radps2: float = math.inf


@dataclass(frozen=True)
class TrialPlan:
    """One trial's geometry, already resolved (planner run, door pose applied)."""

    object_name: str
    opening_unit: str                     # 'rad' or 'm'
    theta3_0_rad: float
    gamma_rad: float
    grasp_pose: Pose2D                    # base_link in odom when grasping
    arm_targets: Mapping[str, float]      # joint name -> rad at the grasp
    success_target: float
    # Base motion since the grasp, in the base frame at the grasp -> estimate (None: the
    # kinematics has no solution there, i.e. the arm could not still hold the handle).
    estimate: Callable[[Pose2D], DoorEstimate | None]
    # Would a straight drive of this many metres still keep the arm in its workspace?
    travel_ok: Callable[[float], bool]
    # Where that straight drive leaves the workspace (m); None: travel_ok alone says.
    straight_end_m: float | None = None
    # The same from where the base really grasped (base_link in odom; optionally the magnet
    # that far (across, into the door) from where the re-aim put it): the end the straight
    # drive's speed is planned to; None: straight_end_m.
    straight_end_at: Callable[..., float] | None = None
    predicted_max_opening: float | None = None
    predicted_success: bool | None = None
    planned_by: str = 'parameters'
    # the theta3(0) asked for, where the plan moved it off a stretched arm (None: not moved)
    asked_theta3_0_rad: float | None = None
    limit_reason: str = ''                # why the straight drive ends (for the result)
    # Arm angles that put the magnet on the handle from where the base really stopped (base_link
    # in odom), or None when it cannot from there; None = use arm_targets as they are. A second
    # argument (across, into the door, m) aims that far from the plate's face centre instead.
    arm_targets_at: Callable[..., Mapping[str, float] | None] | None = None
    # Where the approach stops to bring the arm out before the straight last stretch into
    # grasp_pose (base_link in odom, on grasp_pose's line); None = config.approach.standoff_m.
    pre_grasp_pose: Pose2D | None = None
    # Whether the base (base_link in odom) may stand here on the approach with the arm anywhere
    # between home and arm_targets: clear of the wall and the shut object; None = unchecked.
    approach_clear: Callable[[Pose2D], bool] | None = None
    # Drive-away top speed the planner chose (<= config.drive_speed_mps); None = the config's.
    drive_speed_mps: float | None = None
    # Course correction: (base motion since the grasp, path driven so far) -> the next turn,
    # called right after `estimate` for the same motion; None = this plan only drives straight.
    course: Callable[[Pose2D, float], CourseStep] | None = None
    # The planned drive-away: base_link poses in odom from the grasp to where the model's drive
    # ends (two for the straight line, the model's corrected path for course correction).
    drive_path: tuple[Pose2D, ...] = ()
    # After the release: (base motion since the grasp, the object's opening, metres wanted) ->
    # how far the base may drive straight on from there clear of the wall and of the object
    # standing at that opening; None = unchecked.
    backoff_room: Callable[[Pose2D, float, float], float] | None = None

    def grasped_at(self, plate_offset_m: tuple[float, float]) -> TrialPlan:
        """This plan once the magnet found the plate `plate_offset_m` (across, into the door)
        from where the re-aim aimed it: the straight drive ends where that grasp's arm does."""
        end_at = self.straight_end_at
        if end_at is None:
            return self
        return dataclasses.replace(
            self, straight_end_at=lambda base_in_odom: end_at(base_in_odom, plate_offset_m))


@dataclass(frozen=True)
class SequencerConfig:
    drive_speed_mps: float = 1.0
    drive_accel_mps2: float = 1.0
    # True: course correction (refused for a plan without a course model); False: the
    # straight line; None: course correction where the planner gave the plan a course model
    course_correction: bool | None = False
    # The drive_away's DriveStrategy by its registered name (drive_strategy.DRIVE_STRATEGIES);
    # '': course correction when `course_correction` is on, else the straight line.
    drive_strategy: str = ''
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    grasp_search: SearchConfig = field(default_factory=SearchConfig)
    approach_timeout_s: float = 60.0
    position_arm_timeout_s: float = 15.0
    grasp_timeout_s: float = 3.0
    disengage_timeout_s: float = 3.0
    drive_away_timeout_s: float = 10.0
    release_timeout_s: float = 3.0
    reengage_timeout_s: float = 10.0
    abort_cleanup_timeout_s: float = 10.0
    arm_move_duration_s: float = 2.0
    # position_arm's re-aim: no move when every joint is this close to its corrected angle;
    # otherwise a ramp at about `reaim_speed_radps`, no shorter than `reaim_min_duration_s`
    reaim_skip_rad: float = 0.0005
    reaim_speed_radps: float = 0.4
    reaim_min_duration_s: float = 0.3
    # a move the arm has not followed for this long is sent again (a refused command)
    arm_resend_s: float = 1.5
    joint_tolerance_rad: float = math.radians(1.5)
    grasp_settle_s: float = 0.2
    arm_settle_s: float = 0.2             # the arm still (within arm_rest_rad) before grasping
    arm_rest_rad: float = 0.0005
    release_settle_s: float = 0.5
    reengage_retry_s: float = 0.5
    settled_speed_mps: float = 0.01
    # The grasp rule: the magnet is released only once odometry no older than odom_late_s has
    # shown the base below these speeds for stopped_dwell_s. Older odometry is late: the drive
    # then neither speeds up nor judges its progress by it.
    odom_late_s: float = 0.3
    stopped_speed_mps: float = 0.02
    stopped_turn_rate_radps: float = 0.05
    stopped_dwell_s: float = 0.3
    settled_turn_rate_radps: float = 0.02
    odom_timeout_s: float = 0.5
    source_grace_s: float = 1.0
    stop_hold_s: float = 0.5
    brake_timeout_s: float = 3.0
    # Breakaway / stall: measured travel vs. travel a first-order base following our commands
    # would have made, tolerated by a constant plus a fraction of the expected travel.
    progress_tolerance_m: float = 0.15
    progress_tolerance_fraction: float = 0.25
    base_response_time_s: float = 0.15
    # Breakaway from the arm: a free joint the driver can still measure disagrees with the
    # kinematics for this many ticks in a row.
    breakaway_joint_tolerance_rad: float = math.radians(10.0)
    breakaway_samples: int = 3
    workspace_lookahead_s: float = 0.1
    # The straight drive's speed is planned to stop this short of the workspace limit (the
    # estimate's uncertainty), its last centimetres closing with time constant
    # workspace_settle_s, creeping at no less than workspace_creep_mps until it is there.
    workspace_margin_m: float = 0.0005
    workspace_settle_s: float = 0.5
    workspace_creep_mps: float = 0.01
    course_max_turn_rate_radps: float = 1.0
    # Once the magnet is off, reengage drives the base this much further along its heading
    # (the hand off the handle, the arm clear to spring back) at `backoff_speed_mps` and the
    # drive's acceleration, while the pins drop in; 0 = stay.
    backoff_m: float = 0.15
    backoff_speed_mps: float = 0.2

    def __post_init__(self) -> None:
        for name in ('drive_speed_mps', 'drive_accel_mps2', 'backoff_speed_mps'):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f'{name} must be in (0, 1], got {value}')
        if not 0.0 <= self.backoff_m <= MAX_BACKOFF_M:
            raise ValueError(f'backoff_m must be in [0, {MAX_BACKOFF_M}], got '
                             f'{self.backoff_m}')
        if self.course_correction and self.drive_strategy not in ('', 'course_correction'):
            raise ValueError(f'course_correction is on but drive_strategy is '
                             f'{self.drive_strategy!r}')


@dataclass(frozen=True)
class TrialResult:
    outcome: str                       # 'success', 'unconfirmed', 'failure' or 'aborted'
    reason: str
    max_opening: float
    opening_unit: str
    success_target: float
    time_to_success_s: float | None
    drive_away_s: float | None
    trial_s: float
    aborted_in: str | None = None
    started_from: str = 'approach'     # the first phase: approach, or grasp (operator's grasp)
    unresolved: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    plan: TrialPlan | None = None
    drive_strategy: str = ''           # the drive-away's DriveStrategy by its registered name

    @property
    def success(self) -> bool:
        return self.outcome == 'success'

    def key_values(self) -> dict[str, str]:
        """The result as DiagnosticStatus key-values (SI units in the keys)."""
        unit = self.opening_unit
        kv = {
            'outcome': self.outcome,
            'reason': self.reason,
            f'max_opening_{unit}': f'{self.max_opening:.4f}',
            f'success_target_{unit}': f'{self.success_target:.4f}',
            'time_to_success_s': ('' if self.time_to_success_s is None
                                  else f'{self.time_to_success_s:.3f}'),
            'drive_away_s': '' if self.drive_away_s is None else f'{self.drive_away_s:.3f}',
            'trial_s': f'{self.trial_s:.3f}',
            'aborted_in': self.aborted_in or '',
            'started_from': self.started_from,
            'drive_strategy': self.drive_strategy,
            'unresolved': '; '.join(self.unresolved),
            'notes': '; '.join(self.notes),
        }
        if unit == 'rad':
            kv['max_opening_deg'] = f'{math.degrees(self.max_opening):.2f}'
        if self.plan is not None:
            p = self.plan
            # the start pose in full: theta3_0 = 90 deg is the edge where the door starts to
            # close, and a rounded value read back falls on the wrong side of it
            kv.update({'object': p.object_name, 'theta3_0_rad': repr(float(p.theta3_0_rad)),
                       'gamma_rad': repr(float(p.gamma_rad)), 'planned_by': p.planned_by,
                       'predicted_success': '' if p.predicted_success is None
                       else str(p.predicted_success).lower(),
                       f'predicted_max_opening_{unit}': '' if p.predicted_max_opening is None
                       else f'{p.predicted_max_opening:.4f}'})
            if p.asked_theta3_0_rad is not None:
                kv['asked_theta3_0_rad'] = repr(float(p.asked_theta3_0_rad))
        return kv


@dataclass(frozen=True)
class TickOutput:
    phase: Phase
    opening: float | None
    result: TrialResult | None = None     # set on the one tick the trial finished
