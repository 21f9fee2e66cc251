"""The door-opening trial as a ROS-free state machine.

    idle -> approach -> position_arm -> grasp -> disengage -> drive_away -> release -> reengage
         -> done                                     (any active phase) -> aborted

Shape (py_trees habit): construct with a config -> `setup(robot)` hands in the outputs ->
`start(plan, obs)` -> `tick(obs)` at a fixed rate, never blocking. Everything the sequencer
knows about the world arrives in an `Observation` (the latest messages, stamped with the node's
clock); everything it does goes through a `RobotInterface` whose service calls return
`Request` handles that are polled on later ticks. The kinematics arrive as plain callables in
the `TrialPlan`, so this module has no idea what a door is beyond "an opening estimate".

Safety rules the code is built around:
- Every phase has a timeout and a precondition checked on entry; a failure aborts.
- The moment the base's active source stops being `autonomy` while we hold the base, or an
  e-stop is seen, we stop commanding motion and abort with that reason.
- Aborting commands zero velocity at once and on every tick after, halts an arm move in
  flight, releases the grasp (or holds it while an e-stop latches a rigid arm), tries to
  re-engage the clutches, and lists whatever it could not do in the result.
- Success is claimed only when the kinematic estimate passed the target during a drive-away
  that finished without an abort. Any abort reports `aborted`, never success.
- The grasp: with a grasp-contact sensor (`Observation.grasp_attached` not None) the grasp
  must be confirmed by it, and contact lost during disengage or drive_away aborts at once with
  `grasp lost (breakaway)`. Without one, a released magnet is noticed only indirectly (progress
  mismatch, joints the driver can still see, pins re-locking), which a free-rolling base after a
  clean release can defeat; the result says so in its notes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

from door_opening_behavior.approach import ApproachConfig, ApproachPath, Pose2D, Stage

# /base/active_source values that mean someone else holds the base
HELD_BY_OTHERS = ('teleop', 'joystick', 'e_stop')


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


# Phases in which the sequencer owns the base (publishes /cmd_vel, expects source `autonomy`).
HOLDS_BASE = (Phase.APPROACH, Phase.POSITION_ARM, Phase.GRASP, Phase.DISENGAGE,
              Phase.DRIVE_AWAY)
MOVES_BASE = (Phase.APPROACH, Phase.DRIVE_AWAY)
_STALL_NOTE = 'this process stalled'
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
    room_m: float              # path left before the corrected drive leaves the workspace
    limit: str                 # what ends it there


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
    predicted_max_opening: float | None = None
    predicted_success: bool | None = None
    planned_by: str = 'parameters'
    limit_reason: str = ''                # why the straight drive ends (for the result)
    # Arm angles that put the magnet on the handle from where the base really stopped (base_link
    # in odom), or None when it cannot from there; None = use arm_targets as they are.
    arm_targets_at: Callable[[Pose2D], Mapping[str, float] | None] | None = None
    # Where the approach stops to bring the arm out before the straight last stretch into
    # grasp_pose (base_link in odom, on grasp_pose's line); None = config.approach.standoff_m.
    pre_grasp_pose: Pose2D | None = None
    # Drive-away top speed the planner chose (<= config.drive_speed_mps); None = the config's.
    drive_speed_mps: float | None = None
    # Course correction: (base motion since the grasp, path driven so far) -> the next turn,
    # called right after `estimate` for the same motion; None = this plan only drives straight.
    course: Callable[[Pose2D, float], CourseStep] | None = None


@dataclass(frozen=True)
class SequencerConfig:
    drive_speed_mps: float = 1.0
    drive_accel_mps2: float = 1.0
    course_correction: bool = False
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    approach_timeout_s: float = 60.0
    position_arm_timeout_s: float = 15.0
    grasp_timeout_s: float = 3.0
    disengage_timeout_s: float = 3.0
    drive_away_timeout_s: float = 10.0
    release_timeout_s: float = 3.0
    reengage_timeout_s: float = 10.0
    abort_cleanup_timeout_s: float = 10.0
    arm_move_duration_s: float = 2.0
    joint_tolerance_rad: float = math.radians(1.5)
    grasp_settle_s: float = 0.2
    arm_settle_s: float = 0.2             # the arm still (within arm_rest_rad) before grasping
    arm_rest_rad: float = 0.0005
    release_settle_s: float = 0.5
    reengage_retry_s: float = 0.5
    settled_speed_mps: float = 0.01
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
    course_max_turn_rate_radps: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.drive_speed_mps <= 1.0:
            raise ValueError(f'drive_speed_mps must be in (0, 1], got {self.drive_speed_mps}')
        if not 0.0 < self.drive_accel_mps2 <= 1.0:
            raise ValueError(f'drive_accel_mps2 must be in (0, 1], got {self.drive_accel_mps2}')

    def timeout_s(self, phase: Phase) -> float:
        return getattr(self, f'{phase.value}_timeout_s')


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
    unresolved: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    plan: TrialPlan | None = None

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
        return kv


@dataclass(frozen=True)
class TickOutput:
    phase: Phase
    opening: float | None
    result: TrialResult | None = None     # set on the one tick the trial finished


class _Done:
    """A request that finished before it started (used when nothing needs doing)."""

    def __init__(self, ok: bool, message: str) -> None:
        self._r = (ok, message)

    def done(self) -> bool:
        return True

    def result(self) -> tuple[bool, str]:
        return self._r


def _ramp(current: float, target: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, target - current))


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


class Sequencer:
    """One trial at a time; see the module docstring."""

    def __init__(self, config: SequencerConfig | None = None) -> None:
        self.config = config or SequencerConfig()
        self._robot: RobotInterface | None = None
        self.phase = Phase.IDLE
        self.last_result: TrialResult | None = None
        self.stalls = 0                  # ticks that came after a stall of this process
        self.stall_gap_s = 0.0           # the last stall's gap between ticks
        self._starting: TrialPlan | None = None
        self._reset_trial()

    def setup(self, robot: RobotInterface) -> None:
        self._robot = robot

    # -- trial state ---------------------------------------------------------------------------
    def _reset_trial(self) -> None:
        self._plan: TrialPlan | None = None
        self._trial_start_s = 0.0
        self._phase_start_s = 0.0
        self._last_tick_s: float | None = None
        self._resumed_s = -math.inf     # first tick after a stall of this process
        self._rebase_progress = False   # re-base the progress model on odometry since then
        self._waiting_for = ''
        self._pending: Request | None = None
        self._pending_since_s = 0.0
        self._stamp_s = 0.0            # phase-local timestamp (settling, retries)
        self._last_failure = ''
        self._approach: ApproachPath | None = None
        self._hold_start_s: float | None = None
        self._seen_autonomy = False
        self._source_lost_s: float | None = None
        self._grasp_on = False          # we asked for the magnet and have not released it
        self._clutch_opened = False     # we retracted the pins and have not re-engaged them
        self._arm_moving = False
        self._arm_targets: dict[str, float] | None = None
        self._arm_out = False
        self._arm_out_s = 0.0
        self._arm_rest_ref: dict[str, float | None] | None = None
        self._arm_rest_since = 0.0
        self._v = 0.0
        self._w = 0.0
        self._origin: Pose2D | None = None
        self._drive_start_s: float | None = None
        self._drive_end_s: float | None = None
        self._model_speed = 0.0
        self._expected_travel = 0.0
        self._path_m = 0.0
        self._last_motion = Pose2D(0.0, 0.0, 0.0)
        self._opening: float | None = None
        self._max_opening = 0.0
        self._success_s: float | None = None
        self._grasp_held_at_success = False
        self._braking_since: float | None = None
        self._stop_reason = ''
        self._joint_mismatch = 0
        self._notes: list[str] = []
        self._abort_reason = ''
        self._aborted_in: Phase | None = None
        self._abort_stage = ''
        self._abort_start_s = 0.0
        self._unresolved: list[str] = []
        self._finished_s: float | None = None
        self._halt: Request | None = None

    @property
    def busy(self) -> bool:
        return self.phase in ACTIVE or (self.phase is Phase.ABORTED
                                        and self._abort_stage != 'finished')

    @property
    def opening(self) -> float | None:
        return self._opening

    def _require_robot(self) -> RobotInterface:
        if self._robot is None:
            raise RuntimeError('Sequencer.setup(robot) was not called')
        return self._robot

    # -- commands from outside -----------------------------------------------------------------
    def start(self, plan: TrialPlan, obs: Observation) -> tuple[bool, str]:
        """Begin a trial; refused (False, why) while one runs or the robot is not ours."""
        self._require_robot()
        if self.busy:
            return False, f'a trial is running (phase {self.phase.value})'
        if obs.e_stop:
            return False, 'e-stop is active'
        if obs.active_source in HELD_BY_OTHERS:
            return False, f'base is held by {obs.active_source}'
        if self.config.course_correction and plan.course is None:
            return False, 'course correction is on but the plan has no course model'
        self._starting = plan
        try:
            problem = self._precondition_approach(obs)
        finally:
            self._starting = None
        if problem:
            return False, f'not ready: {problem}'
        self._reset_trial()
        self.last_result = None
        self._plan = plan
        self._trial_start_s = obs.now_s
        self._last_tick_s = obs.now_s
        self._enter(Phase.APPROACH, obs)
        return True, (f'trial started: {plan.object_name}, theta3_0 '
                      f'{math.degrees(plan.theta3_0_rad):.1f} deg, gamma '
                      f'{math.degrees(plan.gamma_rad):.1f} deg ({plan.planned_by})')

    def request_abort(self, reason: str, obs: Observation) -> tuple[bool, str]:
        if not self.busy:
            return False, f'no trial running (phase {self.phase.value})'
        if self.phase is Phase.ABORTED:
            return True, 'already aborting'
        self._abort(reason, obs)
        return True, f'aborting: {reason}'

    # -- the tick ------------------------------------------------------------------------------
    def tick(self, obs: Observation) -> TickOutput:
        robot = self._require_robot()
        now = obs.now_s
        gap = 0.0 if self._last_tick_s is None else max(0.0, now - self._last_tick_s)
        dt = min(0.2, gap)
        self._last_tick_s = now
        finished_before = self.last_result
        if self.phase in ACTIVE and gap > self.config.odom_timeout_s / 2:
            self._note_stall(gap, now)
        if self.phase is Phase.ABORTED and self._abort_stage != 'finished':
            self._tick_abort(obs)
        elif self.phase in ACTIVE:
            reason = self._external_stop(obs)
            if reason is None and now - self._phase_start_s > self.config.timeout_s(self.phase):
                reason = (f'{self.phase.value} timed out after '
                          f'{self.config.timeout_s(self.phase):.1f} s'
                          + (f' waiting for {self._waiting_for}' if self._waiting_for else ''))
            if reason is not None:
                self._abort(reason, obs)
            elif not self._odom_fresh(obs) and not self._odom_lost(obs):
                # stale only because we stalled: act on nothing until the callbacks catch up
                if self.phase in HOLDS_BASE:
                    robot.drive(0.0, 0.0)
            else:
                getattr(self, f'_tick_{self.phase.value}')(obs, dt)
        elif self._finished_s is not None and now - self._finished_s < self.config.stop_hold_s:
            robot.drive(0.0, 0.0)      # a few trailing zeros so the last word is "stop"
        new_result = self.last_result if self.last_result is not finished_before else None
        return TickOutput(self.phase, self._opening, new_result)

    def _external_stop(self, obs: Observation) -> str | None:
        """Reasons to abort that come from outside the trial: e-stop, teleop, lost odometry."""
        cfg = self.config
        if obs.e_stop:
            return 'e-stop active'
        if self.phase in HOLDS_BASE:
            src = obs.active_source
            if src == 'autonomy':
                self._seen_autonomy = True
                self._source_lost_s = None
            elif src in HELD_BY_OTHERS:
                return f'{src} took over the base (active source {src!r})'
            elif self._seen_autonomy:
                # 'none': the bridge saw no fresh command from us for its timeout (a stalled
                # tick on a loaded machine); nobody else holds the base. Abort only if it lasts.
                if self._source_lost_s is None:
                    self._source_lost_s = obs.now_s
                if obs.now_s - self._source_lost_s > cfg.source_grace_s:
                    return (f'base active source is {src!r}, no longer autonomy, for '
                            f'{cfg.source_grace_s:.1f} s')
            elif (self._hold_start_s is not None
                  and obs.now_s - self._hold_start_s > cfg.source_grace_s):
                return (f'base bridge did not select autonomy within {cfg.source_grace_s:.1f} s '
                        f'(active source {src!r})')
        if self.phase in MOVES_BASE and self._odom_lost(obs):
            last = ('none received' if obs.odom is None
                    else f'last {obs.now_s - obs.odom.received_s:.2f} s ago')
            return f'odometry lost (no /odom within {cfg.odom_timeout_s:.2f} s; {last})'
        return None

    def _odom_fresh(self, obs: Observation) -> bool:
        return (obs.odom is not None
                and obs.now_s - obs.odom.received_s <= self.config.odom_timeout_s)

    def _odom_lost(self, obs: Observation) -> bool:
        """Stale, and for longer than the timeout since this process last resumed from a stall.

        While this process is stalled it takes no messages; the node's executor then runs the
        tick timer before the odometry callbacks queued behind the stall, so the first ticks
        after it see an old sample that says nothing about the base bridge. Odometry gets the
        full timeout again from the moment we could listen (the tick holds the base meanwhile).
        """
        return (not self._odom_fresh(obs)
                and obs.now_s - self._resumed_s > self.config.odom_timeout_s)

    def _note_stall(self, gap_s: float, now_s: float) -> None:
        self.stalls += 1
        self.stall_gap_s = gap_s
        self._resumed_s = now_s
        self._rebase_progress = True
        if sum(n.startswith(_STALL_NOTE) for n in self._notes) < 3:   # the node logs them all
            self._notes.append(f'{_STALL_NOTE} {gap_s:.2f} s between ticks in '
                               f'{self.phase.value}')

    # -- phase entry ---------------------------------------------------------------------------
    def _enter(self, phase: Phase, obs: Observation) -> None:
        problem = getattr(self, f'_precondition_{phase.value}', lambda o: None)(obs)
        if problem:
            self._abort(f'precondition of {phase.value} failed: {problem}', obs)
            return
        self.phase = phase
        self._phase_start_s = obs.now_s
        self._stamp_s = obs.now_s
        self._waiting_for = ''
        self._last_failure = ''
        getattr(self, f'_on_enter_{phase.value}', lambda o: None)(obs)

    def _precondition_approach(self, obs: Observation) -> str | None:
        if not self._odom_fresh(obs):
            return 'no fresh /odom'
        if obs.clutch_engaged is not True:
            return f'clutches not reported engaged (/arm/clutch/engaged is {obs.clutch_engaged})'
        # The arm driver reports a joint unknown (NaN) until its module is homed: starting
        # before then would send position_arm a move the driver refuses.
        plan = self._starting or self._plan
        unknown = [n for n in (plan.arm_targets if plan else ())
                   if not _finite((obs.joints or {}).get(n))]
        if unknown:
            return f'arm not ready: {", ".join(unknown)} position unknown (homing?)'
        return None

    def _on_enter_approach(self, obs: Observation) -> None:
        self._hold_start_s = obs.now_s
        self._approach = ApproachPath(self._plan.grasp_pose, self.config.approach,
                                      pre_goal=self._plan.pre_grasp_pose)

    def _precondition_position_arm(self, obs: Observation) -> str | None:
        if obs.clutch_engaged is not True:
            return 'the arm must not move with a clutch open (/arm/clutch/engaged is not true)'
        return None

    def _on_enter_position_arm(self, obs: Observation) -> None:
        # The approach stops within its tolerance, the magnet grasps within millimetres: aim the
        # arm at the handle from the pose the base actually reached.
        targets = dict(self._plan.arm_targets)
        if self._plan.arm_targets_at is not None:
            corrected = self._plan.arm_targets_at(obs.odom.pose)
            if corrected is None:
                self._abort('the handle is out of the arm\'s reach from where the approach '
                            f'stopped ({obs.odom.pose.distance_to(self._plan.grasp_pose):.3f} m '
                            'from the grasp pose)', obs)
                return
            targets.update(corrected)
        self._arm_targets = targets
        self._require_robot().move_arm(targets, self.config.arm_move_duration_s)
        self._arm_moving = True

    def _arm_error(self, obs: Observation) -> str | None:
        """None when every commanded joint is at its grasp angle, else what is off."""
        joints = obs.joints or {}
        for name, target in (self._arm_targets or self._plan.arm_targets).items():
            pos = joints.get(name)
            if not _finite(pos):
                return f'{name} position unknown'
            if abs(pos - target) > self.config.joint_tolerance_rad:
                return (f'{name} at {math.degrees(pos):.1f} deg, grasp angle '
                        f'{math.degrees(target):.1f} deg')
        return None

    def _precondition_grasp(self, obs: Observation) -> str | None:
        err = self._arm_error(obs)
        if err:
            return f'arm not at the grasp angles ({err})'
        if obs.clutch_engaged is not True:
            return 'clutches not engaged'
        return None

    def _on_enter_grasp(self, obs: Observation) -> None:
        self._grasp_on = True
        self._request(self._require_robot().set_gripper_attached(True), obs)

    def _precondition_disengage(self, obs: Observation) -> str | None:
        return None if self._grasp_on else 'grasp not confirmed'

    def _on_enter_disengage(self, obs: Observation) -> None:
        self._clutch_opened = True
        self._request(self._require_robot().set_clutch_engaged(False), obs)

    def _precondition_drive_away(self, obs: Observation) -> str | None:
        if obs.clutch_engaged is not False:
            return 'disengagement not confirmed (/arm/clutch/engaged is not false)'
        if not self._grasp_on:
            return 'grasp not confirmed'
        if obs.grasp_attached is False:
            return 'grasp lost (breakaway): the grasp sensor reports no contact'
        if not self._odom_fresh(obs):
            return 'no fresh /odom'
        return None

    def _on_enter_drive_away(self, obs: Observation) -> None:
        self._origin = obs.odom.pose
        self._drive_start_s = obs.now_s
        self._v = self._w = 0.0
        self._model_speed = 0.0
        self._expected_travel = 0.0
        self._path_m = 0.0
        self._last_motion = Pose2D(0.0, 0.0, 0.0)
        self._opening = 0.0
        if obs.grasp_attached is None:
            self._notes.append('no grasp sensor: a breakaway is detected only from progress '
                               'mismatch, visible joints or pins re-locking')

    def _on_enter_release(self, obs: Observation) -> None:
        self._request(self._require_robot().set_gripper_attached(False), obs)

    def _on_enter_reengage(self, obs: Observation) -> None:
        self._request(self._require_robot().set_clutch_engaged(True), obs)

    def _request(self, request: Request, obs: Observation) -> None:
        self._pending = request
        self._pending_since_s = obs.now_s

    def _take_result(self) -> tuple[bool, str] | None:
        """The pending request's result once it is done (then forgotten), else None."""
        if self._pending is None or not self._pending.done():
            return None
        try:
            ok, msg = self._pending.result()
        except Exception as exc:  # a failed call is an answer too: "no"
            ok, msg = False, f'{type(exc).__name__}: {exc}'
        self._pending = None
        return bool(ok), str(msg)

    # -- phase ticks ---------------------------------------------------------------------------
    def _stop_base(self) -> None:
        self._v = self._w = 0.0
        self._require_robot().drive(0.0, 0.0)

    def _settled(self, obs: Observation) -> bool:
        return (abs(obs.odom.speed_mps) <= self.config.settled_speed_mps
                and abs(obs.odom.turn_rate_radps) <= self.config.settled_turn_rate_radps)

    def _tick_waypoint(self, obs: Observation) -> None:
        """At the pre-grasp pose: bring the arm out to the grasp angles (clear of the door
        here), then carry on along the line into the grasp pose."""
        self._stop_base()
        if not self._arm_out:
            self._waiting_for = 'the base to come to rest at the pre-grasp pose'
            if not self._settled(obs):
                return
            if obs.clutch_engaged is not True:
                self._abort('the arm must not move with a clutch open (/arm/clutch/engaged '
                            'is not true)', obs)
                return
            self._require_robot().move_arm(dict(self._plan.arm_targets),
                                           self.config.arm_move_duration_s)
            self._arm_moving = self._arm_out = True
            self._arm_out_s = obs.now_s
            return
        err = self._arm_error(obs)
        if err is not None:
            self._waiting_for = f'the arm out at the grasp angles ({err})'
            if obs.now_s - self._arm_out_s > self.config.position_arm_timeout_s:
                self._abort(f'position_arm timed out after '
                            f'{self.config.position_arm_timeout_s:.1f} s at the pre-grasp pose '
                            f'waiting for the arm out at the grasp angles ({err})', obs)
            return
        self._arm_moving = False
        self._approach.proceed()

    def _tick_approach(self, obs: Observation, dt: float) -> None:
        robot = self._require_robot()
        if self._approach.stage is Stage.WAYPOINT:
            self._tick_waypoint(obs)
            return
        if self._approach.stage is not Stage.DONE:
            cmd = self._approach.update(obs.odom.pose, dt, moving=not self._settled(obs))
            if cmd.stage is Stage.FAILED:
                self._abort(self._approach.failure, obs)
                return
            if cmd.stage is Stage.WAYPOINT:
                self._tick_waypoint(obs)
                return
            if cmd.stage is not Stage.DONE:
                self._waiting_for = f'the grasp pose ({cmd.stage.value})'
                robot.drive(cmd.speed_mps, cmd.turn_rate_radps)
                return
            self._stamp_s = obs.now_s
        self._stop_base()
        self._waiting_for = 'the base to come to rest at the grasp pose'
        if self._settled(obs):
            self._enter(Phase.POSITION_ARM, obs)

    def _arm_at_rest(self, obs: Observation) -> bool:
        """The commanded joints have not moved (beyond `arm_rest_rad`) for `arm_settle_s`: a
        ramp still finishing inside the tolerance would push the rigid arm against the fresh
        grasp (and tear the magnet off)."""
        joints = obs.joints or {}
        now = {n: joints.get(n) for n in (self._arm_targets or self._plan.arm_targets)}
        last = self._arm_rest_ref
        if last is None or any(not _finite(now[n]) or abs(now[n] - last[n])
                               > self.config.arm_rest_rad for n in now):
            self._arm_rest_ref, self._arm_rest_since = now, obs.now_s
            return False
        return obs.now_s - self._arm_rest_since >= self.config.arm_settle_s

    def _tick_position_arm(self, obs: Observation, dt: float) -> None:
        self._stop_base()
        err = self._arm_error(obs)
        at_rest = self._arm_at_rest(obs)
        if err is None and at_rest:
            self._arm_moving = False
            self._enter(Phase.GRASP, obs)
        elif err is None:
            self._waiting_for = 'the arm to come to rest at the grasp angles'
        else:
            self._waiting_for = f'the arm at the grasp angles ({err})'

    def _tick_grasp(self, obs: Observation, dt: float) -> None:
        self._stop_base()
        if self._pending is not None:
            self._waiting_for = 'the gripper to confirm attachment'
            res = self._take_result()
            if res is None:
                return
            ok, msg = res
            if not ok:
                self._abort(f'grasp failed: {msg}', obs)
                return
            self._stamp_s = obs.now_s
        self._waiting_for = 'the grasp to settle'
        if obs.now_s - self._stamp_s < self.config.grasp_settle_s:
            return
        if obs.grasp_attached is False:   # the phase timeout ends this if it never comes
            self._waiting_for = 'the grasp sensor to confirm contact'
            return
        self._enter(Phase.DISENGAGE, obs)

    def _grasp_lost(self, obs: Observation, where: str) -> str | None:
        if obs.grasp_attached is False:
            return f'grasp lost (breakaway): the grasp sensor reports no contact {where}'
        return None

    def _tick_disengage(self, obs: Observation, dt: float) -> None:
        self._stop_base()
        lost = self._grasp_lost(obs, 'while disengaging')
        if lost:
            self._abort(lost, obs)
            return
        if self._pending is not None:
            self._waiting_for = 'the arm driver to retract the clutch pins'
            res = self._take_result()
            if res is None:
                return
            ok, msg = res
            if not ok:
                self._abort(f'disengaging the clutches failed: {msg}', obs)
                return
        self._waiting_for = 'the pin sensors to confirm disengagement'
        if obs.clutch_engaged is False:
            self._enter(Phase.DRIVE_AWAY, obs)

    def _begin_braking(self, obs: Observation, why: str) -> None:
        if self._braking_since is None:
            self._braking_since = obs.now_s
            self._stop_reason = why

    def _tick_drive_away(self, obs: Observation, dt: float) -> None:
        cfg, plan, robot = self.config, self._plan, self._require_robot()
        motion = obs.odom.pose.relative_to(self._origin)
        # distance driven along the path (a corrected course curves; x alone would fall short)
        self._path_m += math.hypot(motion.x_m - self._last_motion.x_m,
                                   motion.y_m - self._last_motion.y_m)
        self._last_motion = motion
        travel = self._path_m
        est = plan.estimate(motion)
        course = (plan.course(motion, travel) if cfg.course_correction
                  and plan.course is not None and est is not None else None)
        if est is None:
            self._begin_braking(obs, f'the kinematics has no solution {travel:.3f} m into the '
                                     'drive (the arm cannot still hold the handle there)')
        else:
            self._opening = est.opening
            self._max_opening = max(self._max_opening, est.opening)
            if self._success_s is None and est.opening >= plan.success_target:
                self._success_s = obs.now_s - self._drive_start_s
                self._grasp_held_at_success = obs.grasp_attached is True
                self._begin_braking(obs, 'success target reached')
        breakaway = self._breakaway(obs, est, travel, dt)
        if breakaway:
            self._abort(breakaway, obs)
            return
        if self._braking_since is None:
            brake_m = self._v * self._v / (2.0 * cfg.drive_accel_mps2)
            # The base answers a stop only after its response time: count that travel too.
            margin = brake_m + self._v * (cfg.workspace_lookahead_s + cfg.base_response_time_s)
            if course is not None:
                if course.room_m < margin:
                    self._begin_braking(obs, f'kinematic limit ({course.limit}): braking '
                                             f'{travel:.3f} m into the corrected drive to stay '
                                             'inside the arm workspace')
            elif not plan.travel_ok(motion.x_m + margin):
                why = f' ({plan.limit_reason})' if plan.limit_reason else ''
                self._begin_braking(obs, f'kinematic limit{why}: braking {travel:.3f} m into '
                                         'the drive to stay inside the arm workspace')
        top = min(cfg.drive_speed_mps, plan.drive_speed_mps or cfg.drive_speed_mps)
        target = 0.0 if self._braking_since is not None else top
        self._v = max(0.0, _ramp(self._v, target, cfg.drive_accel_mps2 * dt))
        self._w = 0.0
        if course is not None and self._v > 0.0:
            limit = cfg.course_max_turn_rate_radps
            self._w = max(-limit, min(limit, course.curvature_per_m * self._v))
        robot.drive(self._v, self._w)
        if self._braking_since is None:
            self._waiting_for = 'the success target or the workspace limit'
            return
        self._waiting_for = 'the base to stop'
        at_rest = (self._v == 0.0 and abs(obs.odom.speed_mps) <= cfg.settled_speed_mps)
        if at_rest or obs.now_s - self._braking_since > cfg.brake_timeout_s:
            if not at_rest:
                self._notes.append(f'base still moving {obs.odom.speed_mps:.3f} m/s when '
                                   'braking timed out')
            self._drive_end_s = obs.now_s
            self._stop_base()
            self._enter(Phase.RELEASE, obs)

    def _breakaway(self, obs: Observation, est: DoorEstimate | None, travel: float,
                   dt: float) -> str | None:
        """Why the grasp (or the drive) is no longer what the kinematics assumes, if it isn't."""
        cfg = self.config
        lost = self._grasp_lost(obs, f'{travel:.3f} m into the drive')
        if lost:
            return lost
        if obs.clutch_engaged is True:
            return ('breakaway: clutch pins report locked during drive_away '
                    '(the joints sprang back, so the grasp is lost)')
        if self._rebase_progress:
            if obs.odom.received_s < self._resumed_s:
                return None       # no odometry from after our stall yet: nothing to compare
            # While we were stalled the base ran on (the bridge stopped it on its command
            # timeout) with nobody counting: take up the drive from where odometry says it is.
            self._rebase_progress = False
            self._expected_travel = travel
            self._model_speed = self._v = max(0.0, obs.odom.speed_mps)
        # Progress: a first-order model of the base following our commands.
        alpha = min(1.0, dt / max(cfg.base_response_time_s, 1e-6))
        self._model_speed += (self._v - self._model_speed) * alpha
        self._expected_travel += self._model_speed * dt
        allowed = cfg.progress_tolerance_m + cfg.progress_tolerance_fraction * abs(
            self._expected_travel)
        if abs(travel - self._expected_travel) > allowed:
            return (f'progress mismatch: commanded {self._expected_travel:.3f} m, odometry '
                    f'{travel:.3f} m (stall, slip or breakaway)')
        if est is not None and obs.joints:
            for name, expected in est.joints.items():
                pos = obs.joints.get(name)
                if _finite(pos) and abs(pos - expected) > cfg.breakaway_joint_tolerance_rad:
                    self._joint_mismatch += 1
                    if self._joint_mismatch >= cfg.breakaway_samples:
                        return (f'breakaway: {name} at {math.degrees(pos):.1f} deg, the door '
                                f'kinematics expects {math.degrees(expected):.1f} deg')
                    break
            else:
                self._joint_mismatch = 0
        return None

    def _tick_release(self, obs: Observation, dt: float) -> None:
        self._stop_base()
        if self._pending is not None:
            self._waiting_for = 'the gripper to release'
            res = self._take_result()
            if res is None:
                return
            ok, msg = res
            if not ok:
                self._abort(f'release failed: {msg}', obs)
                return
            self._grasp_on = False
            self._stamp_s = obs.now_s
        self._waiting_for = 'the springs to return the joints'
        if obs.now_s - self._stamp_s >= self.config.release_settle_s:
            self._enter(Phase.REENGAGE, obs)

    def _tick_reengage(self, obs: Observation, dt: float) -> None:
        self._stop_base()
        robot = self._require_robot()
        if self._pending is not None:
            self._waiting_for = 'the clutches to re-engage'
            res = self._take_result()
            if res is None:
                return
            ok, msg = res
            self._stamp_s = obs.now_s
            if not ok:
                self._last_failure = msg
                return
            self._last_failure = ''        # accepted: now wait for the pin sensors
        if obs.clutch_engaged is True:
            self._clutch_opened = False
            self._finish(obs)
            return
        self._waiting_for = ('the pin sensors to report locked'
                             + (f' (last refusal: {self._last_failure})'
                                if self._last_failure else ''))
        if self._last_failure and obs.now_s - self._stamp_s >= self.config.reengage_retry_s:
            self._request(robot.set_clutch_engaged(True), obs)

    # -- ending --------------------------------------------------------------------------------
    def _finish(self, obs: Observation) -> None:
        plan = self._plan
        if self._success_s is not None and self._grasp_held_at_success:
            outcome, reason = 'success', (f'estimate passed the target after '
                                          f'{self._success_s:.2f} s of drive_away')
        elif self._success_s is not None:
            # The estimate comes from odometry through the kinematics and assumes the grasp
            # held; without a contact sensor a breakaway is invisible, so never claim success.
            outcome, reason = 'unconfirmed', (
                f'estimate passed the target after {self._success_s:.2f} s of drive_away, but '
                'no grasp sensor confirmed the handle was still held: the door may not be open')
        else:
            outcome = 'failure'
            reason = self._stop_reason or 'the target was not reached'
            reason += (f'; max estimated opening {self._max_opening:.4f} '
                       f'{plan.opening_unit} < target {plan.success_target:.4f}')
        self.phase = Phase.DONE
        self._finished_s = obs.now_s
        self._publish_result(outcome, reason, obs)

    def _publish_result(self, outcome: str, reason: str, obs: Observation) -> None:
        drive_s = None
        if self._drive_start_s is not None:
            drive_s = (self._drive_end_s or obs.now_s) - self._drive_start_s
        self.last_result = TrialResult(
            outcome=outcome, reason=reason, max_opening=self._max_opening,
            opening_unit=self._plan.opening_unit, success_target=self._plan.success_target,
            time_to_success_s=self._success_s if outcome == 'success' else None,
            drive_away_s=drive_s, trial_s=obs.now_s - self._trial_start_s,
            aborted_in=self._aborted_in.value if self._aborted_in else None,
            unresolved=tuple(self._unresolved), notes=tuple(self._notes), plan=self._plan)

    def _abort(self, reason: str, obs: Observation) -> None:
        """Stop now; the clean-up (release / re-engage) runs on the following ticks."""
        if self.phase is Phase.ABORTED:
            return
        robot = self._require_robot()
        self._stop_base()
        self._aborted_in = self.phase
        self._abort_reason = reason
        self.phase = Phase.ABORTED
        self._abort_start_s = obs.now_s
        if self._drive_start_s is not None and self._drive_end_s is None:
            self._drive_end_s = obs.now_s
        if self._success_s is not None:
            self._notes.append(f'estimate had passed the target at {self._success_s:.2f} s, '
                               'but the trial aborted, so no success is claimed')
        if self._arm_moving:
            self._halt = robot.halt_arm()
            self._arm_moving = False
        # A request still in flight (say, magnet on) must land before we undo it.
        self._abort_stage = 'drain'
        self._tick_abort(obs)

    def _tick_abort(self, obs: Observation) -> None:
        cfg, robot = self.config, self._require_robot()
        self._stop_base()
        late = obs.now_s - self._abort_start_s > cfg.abort_cleanup_timeout_s
        if self._halt is not None and self._halt.done():
            ok, msg = self._halt.result()
            if not ok:
                self._unresolved.append(f'arm halt refused: {msg}')
            self._halt = None
        if self._abort_stage == 'drain':
            if self._pending is not None and not self._pending.done() and not late:
                return
            if self._pending is not None and not self._pending.done():
                self._unresolved.append('a service call never answered')
            self._pending = None
            self._abort_stage = 'release'
        if self._abort_stage == 'release':
            if self._grasp_on:
                if obs.e_stop:
                    # Everything holds still under an e-stop: letting go now would let the
                    # springs swing free joints back and the door swing on.
                    self._notes.append('grasp held: the e-stop latches the robot in place')
                    self._unresolved.append('gripper still attached (held during e-stop)')
                    self._abort_stage = 'reengage'
                else:
                    self._request(robot.set_gripper_attached(False), obs)
                    self._abort_stage = 'releasing'
            else:
                self._abort_stage = 'reengage'
        if self._abort_stage == 'releasing':
            res = self._take_result()
            if res is None and not late:
                return
            if res is not None and res[0]:
                self._grasp_on = False
            else:
                self._unresolved.append('gripper not released: '
                                        + (res[1] if res else 'no answer'))
            self._stamp_s = obs.now_s
            self._abort_stage = 'settle'
        if self._abort_stage == 'settle':
            if obs.now_s - self._stamp_s < cfg.release_settle_s and not late:
                return
            self._abort_stage = 'reengage'
        if self._abort_stage == 'reengage':
            if obs.clutch_engaged is True and not self._clutch_opened:
                self._abort_stage = 'finish'
            elif obs.e_stop and self._grasp_on:
                self._unresolved.append('clutches left open: the e-stop holds the grasp, and '
                                        'the pins lock only once the joints are back')
                self._abort_stage = 'finish'
            else:
                self._request(robot.set_clutch_engaged(True), obs)
                self._abort_stage = 'reengaging'
                self._last_failure = ''
        if self._abort_stage == 'reengaging':
            res = self._take_result()
            if res is not None and not res[0]:
                self._last_failure = res[1]
                self._stamp_s = obs.now_s
            if res is not None and res[0]:
                self._stamp_s = obs.now_s        # accepted; wait for the pin sensors
                self._last_failure = ''
            if obs.clutch_engaged is True and self._pending is None:
                self._clutch_opened = False
                self._abort_stage = 'finish'
            elif late:
                self._unresolved.append('clutches not re-engaged: '
                                        + (self._last_failure or 'pin sensors never reported '
                                                                 'locked'))
                self._pending = None
                self._abort_stage = 'finish'
            elif (self._pending is None and self._last_failure
                  and obs.now_s - self._stamp_s >= cfg.reengage_retry_s):
                self._request(robot.set_clutch_engaged(True), obs)
            else:
                return
        if self._abort_stage == 'finish':
            self._abort_stage = 'finished'
            self._finished_s = obs.now_s
            self._stop_base()
            self._publish_result('aborted', self._abort_reason, obs)
