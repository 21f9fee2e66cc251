"""The trial's active phases, one handler class each, and the table the sequencer runs them from.

    approach -> position_arm -> grasp -> disengage -> drive_away -> release -> reengage -> done
                                (from an operator's grasp the trial begins at grasp)

A handler has a timeout, may have a precondition (checked on entry; a failure aborts) and an
entry action, and is ticked while its phase lasts. Handlers keep no state of their own: the
trial's is in `TrialState`, and they act through the `PhaseContext` (the sequencer). The table
is checked when it is built: every active phase has exactly one handler, and a handler defining
a public method that is not one of the hooks (a misspelt `tick`, say) is refused at class
definition rather than never called.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping
from typing import ClassVar

from door_opening_behavior.approach import (
    ApproachPath,
    Pose2D,
    SmoothApproach,
    Stage,
    plan_smooth_path,
)
from door_opening_behavior.braking import Braking
from door_opening_behavior.breakaway import (
    BreakawayDetector,
    JointAgreement,
    ProgressModel,
    grasp_lost,
)
from door_opening_behavior.grasp_search import GraspSearch, SearchMove, pattern_duration_s
from door_opening_behavior.trial_state import (
    BackoffState,
    DriveState,
    PhaseContext,
    TrialState,
    why_not_stopped,
)
from door_opening_behavior.trial_types import (
    ACTIVE,
    DoorEstimate,
    Observation,
    Phase,
    SequencerConfig,
    known,
)

_HOOKS = frozenset({'timeout_s', 'precondition', 'enter', 'tick'})
# The back-off stops once it is this close to its distance: its speed, planned to stop there
# after the drive's look-ahead and response lag, closes the last centimetre with a time
# constant of that lag (half a second more for nothing the back-off needs).
BACKOFF_TOLERANCE_M = 0.01
# the guarded search: a move's target counts as reached this close, or passed this long after
# its ramp time (blocked); each move's allowance on top of its ramp time for the phase timeout
_SEARCH_REACHED_RAD = 0.002
_SEARCH_BLOCKED_S = 0.2
_SEARCH_MOVE_OVERHEAD_S = 0.3


class PhaseHandler(ABC):
    phase: ClassVar[Phase]

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        stray = sorted(name for name, value in vars(cls).items()
                       if callable(value) and not name.startswith('_') and name not in _HOOKS)
        if stray:
            raise TypeError(f'{cls.__name__}: {", ".join(stray)} is not a phase hook (hooks: '
                            f'{", ".join(sorted(_HOOKS))}; helpers start with _)')

    @abstractmethod
    def timeout_s(self, config: SequencerConfig) -> float:
        """How long the phase may last before the trial aborts."""

    def precondition(self, trial: TrialState, config: SequencerConfig,
                     obs: Observation) -> str | None:
        """Why the phase cannot be entered now, or None."""
        return None

    def enter(self, ctx: PhaseContext, obs: Observation) -> None:
        """Runs once the phase is entered (may abort); nothing by default."""
        return None

    @abstractmethod
    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        """One tick of the phase; fresh odometry is guaranteed."""


def phase_table(handlers: Iterable[PhaseHandler]) -> dict[Phase, PhaseHandler]:
    """Phase -> handler, refused unless each active phase has exactly one."""
    table: dict[Phase, PhaseHandler] = {}
    for handler in handlers:
        phase = handler.phase
        if phase in table:
            raise ValueError(f'two handlers for phase {phase.value}: '
                             f'{type(table[phase]).__name__}, {type(handler).__name__}')
        if phase not in ACTIVE:
            raise ValueError(f'{type(handler).__name__}: {phase.value} is not an active phase')
        table[phase] = handler
    missing = [p.value for p in ACTIVE if p not in table]
    if missing:
        raise ValueError(f'no handler for phase {", ".join(missing)}')
    return table


# -- helpers shared by the phases ----------------------------------------------------------------
def _settled(config: SequencerConfig, obs: Observation) -> bool:
    return (abs(obs.odom.speed_mps) <= config.settled_speed_mps
            and abs(obs.odom.turn_rate_radps) <= config.settled_turn_rate_radps)


def _grasp_targets(trial: TrialState) -> Mapping[str, float]:
    return trial.arm.targets or trial.plan.arm_targets


def _send_arm_out(ctx: PhaseContext, obs: Observation) -> None:
    """Command the arm out to the plan's grasp angles, and note when and after how many of
    the arm driver's refusals (`_refused_since_out`)."""
    arm = ctx.trial.arm
    ctx.robot.move_arm(dict(ctx.trial.plan.arm_targets), ctx.config.arm_move_duration_s)
    arm.moving = arm.out = True
    arm.out_s = obs.now_s
    arm.refusals_at_out = obs.health.arm_refusals


def _refused_since_out(trial: TrialState, obs: Observation) -> str:
    """The arm driver's refusals since the arm was sent out, for a wait that timed out: the
    command goes out on a topic, so its refusal is heard only in the driver's status."""
    refused = obs.health.arm_refusals - trial.arm.refusals_at_out
    if refused <= 0:
        return ''
    return (f'; arm_driver refused {refused} command(s) since, the last: '
            f'{obs.health.arm_last_refusal}')


def _arm_error(trial: TrialState, config: SequencerConfig, obs: Observation) -> str | None:
    """None when every commanded joint is at its grasp angle, else what is off."""
    joints = obs.joints or {}
    for name, target in _grasp_targets(trial).items():
        pos = joints.get(name)
        if not known(pos):
            return f'{name} position unknown'
        if abs(pos - target) > config.joint_tolerance_rad:
            return (f'{name} at {math.degrees(pos):.1f} deg, grasp angle '
                    f'{math.degrees(target):.1f} deg')
    return None


def _answer_accepted(ctx: PhaseContext, obs: Observation, waiting_for: str,
                     refused: str) -> bool:
    """Whether the request in flight has been answered yes. Until it answers the phase waits
    for it (`waiting_for`); a no aborts the trial (`refused: <the answer>`)."""
    ctx.trial.waiting_for = waiting_for
    res = ctx.trial.take_result()
    if res is None:
        return False
    ok, msg = res
    if not ok:
        ctx.abort_trial(f'{refused}: {msg}', obs)
    return ok


def _arm_at_rest(trial: TrialState, config: SequencerConfig, obs: Observation) -> bool:
    """The commanded joints have not moved (beyond `arm_rest_rad`) for `arm_settle_s`: a ramp
    still finishing inside the tolerance would push the rigid arm against the fresh grasp (and
    tear the magnet off)."""
    arm = trial.arm
    joints = obs.joints or {}
    now = {n: joints.get(n) for n in _grasp_targets(trial)}
    last = arm.rest_ref
    if last is None or any(not known(now[n]) or abs(now[n] - last[n]) > config.arm_rest_rad
                           for n in now):
        arm.rest_ref, arm.rest_since_s = now, obs.now_s
        return False
    return obs.now_s - arm.rest_since_s >= config.arm_settle_s


def _resend_if_ignored(ctx: PhaseContext, obs: Observation) -> None:
    """The arm, short of its targets, has not moved for `arm_resend_s` since the last move was
    sent (the driver refused it: a module that did not answer in time): send it again."""
    cfg, trial, arm = ctx.config, ctx.trial, ctx.trial.arm
    if obs.now_s - arm.rest_since_s >= cfg.arm_resend_s and \
            obs.now_s - arm.sent_s >= cfg.arm_resend_s:
        ctx.robot.move_arm(dict(_grasp_targets(trial)), cfg.arm_move_duration_s)
        arm.moving = True
        arm.sent_s = obs.now_s
        trial.notes.append('arm move sent again: the arm had not moved')


# -- the phases ----------------------------------------------------------------------------------
class Approach(PhaseHandler):
    """Drive to the grasp pose. Along a smooth path (`SmoothApproach`, when the plan can check
    the path's clearance and a clear one exists) the arm goes out to its grasp angles at once,
    while the base drives; otherwise along turn-drive-turn legs (`ApproachPath`) with a stop
    at the pre-grasp pose to bring the arm out."""

    phase = Phase.APPROACH

    def timeout_s(self, config: SequencerConfig) -> float:
        return config.approach_timeout_s

    def precondition(self, trial: TrialState, config: SequencerConfig,
                     obs: Observation) -> str | None:
        if not obs.odom_fresh(config.odom_timeout_s):
            return 'no fresh /odom'
        if obs.clutch_engaged is not True:
            return f'clutches not reported engaged (/arm/clutch/engaged is {obs.clutch_engaged})'
        # The arm driver reports a joint unknown (NaN) until its module is homed: starting
        # before then would send position_arm a move the driver refuses.
        unknown = [n for n in trial.plan.arm_targets if not known((obs.joints or {}).get(n))]
        if unknown:
            return f'arm not ready: {", ".join(unknown)} position unknown (homing?)'
        return None

    def enter(self, ctx: PhaseContext, obs: Observation) -> None:
        trial, cfg, plan = ctx.trial, ctx.config, ctx.trial.plan
        path = None
        # A base already at the grasp pose (an operator put it there, or a trial starts where
        # the last one was set up) only turns in place if need be: a smooth path would drive
        # out and back in along the last stretch.
        there = obs.odom.pose.distance_to(plan.grasp_pose) <= cfg.approach.position_tolerance_m
        if plan.approach_clear is not None and not there:
            path = plan_smooth_path(obs.odom.pose, plan.grasp_pose, cfg.approach,
                                    plan.approach_clear)
        if path is None:
            trial.approach = ApproachPath(plan.grasp_pose, cfg.approach,
                                          pre_goal=plan.pre_grasp_pose)
            return
        trial.approach = SmoothApproach(plan.grasp_pose, path, cfg.approach,
                                        plan.approach_clear)
        _send_arm_out(ctx, obs)
        trial.arm.sent_s = obs.now_s

    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        trial, approach = ctx.trial, ctx.trial.approach
        if isinstance(approach, SmoothApproach):
            self._tick_smooth(ctx, obs, dt_s)
            return
        if approach.stage is Stage.WAYPOINT:
            self._tick_waypoint(ctx, obs)
            return
        if approach.stage is not Stage.DONE:
            cmd = approach.update(obs.odom.pose, dt_s, moving=not _settled(ctx.config, obs))
            if cmd.stage is Stage.FAILED:
                ctx.abort_trial(approach.failure, obs)
                return
            if cmd.stage is Stage.WAYPOINT:
                self._tick_waypoint(ctx, obs)
                return
            if cmd.stage is not Stage.DONE:
                trial.waiting_for = f'the grasp pose ({cmd.stage.value})'
                ctx.robot.drive(cmd.speed_mps, cmd.turn_rate_radps)
                return
            trial.stamp_s = obs.now_s
        ctx.stop_base()
        trial.waiting_for = 'the base to come to rest at the grasp pose'
        if _settled(ctx.config, obs):
            ctx.enter_phase(Phase.POSITION_ARM, obs)

    def _tick_smooth(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        """Follow the path; position_arm once the base rests at the grasp pose and the arm,
        sent out at the start, is at its grasp angles."""
        cfg, trial, approach = ctx.config, ctx.trial, ctx.trial.approach
        if approach.stage is not Stage.DONE:
            cmd = approach.update(obs.odom.pose, dt_s, moving=not _settled(cfg, obs))
            if cmd.stage is Stage.FAILED:
                ctx.abort_trial(approach.failure, obs)
                return
            if cmd.stage is not Stage.DONE:
                trial.waiting_for = f'the grasp pose ({cmd.stage.value})'
                ctx.robot.drive(cmd.speed_mps, cmd.turn_rate_radps)
                return
        ctx.stop_base()
        err = _arm_error(trial, cfg, obs)
        at_rest = _arm_at_rest(trial, cfg, obs)
        if err is not None:
            trial.waiting_for = f'the arm out at the grasp angles ({err})'
            _resend_if_ignored(ctx, obs)
            if obs.now_s - trial.arm.out_s > cfg.position_arm_timeout_s:
                ctx.abort_trial(f'position_arm timed out after {cfg.position_arm_timeout_s:.1f} '
                                f's of the approach waiting for the arm out at the grasp angles '
                                f'({err}){_refused_since_out(trial, obs)}', obs)
            return
        trial.arm.moving = not at_rest
        trial.waiting_for = 'the base to come to rest at the grasp pose'
        if _settled(cfg, obs):
            ctx.enter_phase(Phase.POSITION_ARM, obs)

    def _tick_waypoint(self, ctx: PhaseContext, obs: Observation) -> None:
        """At the pre-grasp pose: bring the arm out to the grasp angles (clear of the door
        here), then carry on along the line into the grasp pose."""
        cfg, trial, arm = ctx.config, ctx.trial, ctx.trial.arm
        ctx.stop_base()
        if not arm.out:
            trial.waiting_for = 'the base to come to rest at the pre-grasp pose'
            if not _settled(cfg, obs):
                return
            if obs.clutch_engaged is not True:
                ctx.abort_trial('the arm must not move with a clutch open (/arm/clutch/engaged '
                                'is not true)', obs)
                return
            _send_arm_out(ctx, obs)
            return
        err = _arm_error(trial, cfg, obs)
        if err is not None:
            trial.waiting_for = f'the arm out at the grasp angles ({err})'
            if obs.now_s - arm.out_s > cfg.position_arm_timeout_s:
                ctx.abort_trial(f'position_arm timed out after {cfg.position_arm_timeout_s:.1f} s '
                                'at the pre-grasp pose waiting for the arm out at the grasp '
                                f'angles ({err}){_refused_since_out(trial, obs)}', obs)
            return
        arm.moving = False
        trial.approach.proceed()


class PositionArm(PhaseHandler):
    """Aim the arm at the handle from where the base stopped, and let it come to rest."""

    phase = Phase.POSITION_ARM

    def timeout_s(self, config: SequencerConfig) -> float:
        return config.position_arm_timeout_s

    def precondition(self, trial: TrialState, config: SequencerConfig,
                     obs: Observation) -> str | None:
        if obs.clutch_engaged is not True:
            return 'the arm must not move with a clutch open (/arm/clutch/engaged is not true)'
        return None

    def enter(self, ctx: PhaseContext, obs: Observation) -> None:
        # The approach stops within its tolerance: aim the arm at the handle (the search's
        # standoff in front of it) from the pose the base reached, by odometry. An arm already
        # there (to `reaim_skip_rad`) is not moved again; a small re-aim takes a short ramp.
        cfg, plan = ctx.config, ctx.trial.plan
        targets = dict(plan.arm_targets)
        if plan.arm_targets_at is not None:
            # without a grasp sensor no search can close the standoff: onto the plate
            standoff = cfg.grasp_search.standoff_m if obs.grasp_attached is not None else 0.0
            corrected = (plan.arm_targets_at(obs.odom.pose, cfg.grasp_search.start_m)
                         if standoff > 0.0 else plan.arm_targets_at(obs.odom.pose))
            if corrected is None:
                ctx.abort_trial('the handle is out of the arm\'s reach from where the approach '
                                f'stopped ({obs.odom.pose.distance_to(plan.grasp_pose):.3f} m '
                                'from the grasp pose)', obs)
                return
            targets.update(corrected)
        ctx.trial.arm.targets = targets
        joints = obs.joints or {}
        off = [abs(joints[n] - t) if known(joints.get(n)) else math.inf
               for n, t in targets.items()]
        largest = max(off, default=0.0)
        if largest <= cfg.reaim_skip_rad:
            return
        duration = cfg.arm_move_duration_s
        if math.isfinite(largest):
            duration = min(duration, max(cfg.reaim_min_duration_s,
                                         largest / cfg.reaim_speed_radps))
        ctx.robot.move_arm(targets, duration)
        ctx.trial.arm.moving = True
        ctx.trial.arm.sent_s = obs.now_s

    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        trial = ctx.trial
        ctx.stop_base()
        err = _arm_error(trial, ctx.config, obs)
        at_rest = _arm_at_rest(trial, ctx.config, obs)
        if err is None and at_rest:
            trial.arm.moving = False
            ctx.enter_phase(Phase.GRASP, obs)
        elif err is None:
            trial.waiting_for = 'the arm to come to rest at the grasp angles'
        else:
            trial.waiting_for = f'the arm at the grasp angles ({err})'
            _resend_if_ignored(ctx, obs)


class Grasp(PhaseHandler):
    """Magnet on; confirmed by the driver, settled, and by the contact sensor if there is one.

    A sensor still reading no contact after the settle time (the approach stopped where
    odometry, not the door, put it) starts the guarded search (`grasp_search.py`): the arm,
    clutches engaged, moves the magnet through offsets from the estimated plate face, each
    aimed by the re-aim's kinematics from the base pose, and stops where the sensor confirms.
    From the operator's grasp (no re-aim in the plan) or without a sensor it only waits."""

    phase = Phase.GRASP

    def timeout_s(self, config: SequencerConfig) -> float:
        """With the search's time: without a search `grasp_timeout_s` ends it (`tick`)."""
        return config.grasp_timeout_s + pattern_duration_s(config.grasp_search,
                                                           _SEARCH_MOVE_OVERHEAD_S)

    def precondition(self, trial: TrialState, config: SequencerConfig,
                     obs: Observation) -> str | None:
        err = _arm_error(trial, config, obs)
        if err:
            return f'arm not at the grasp angles ({err})'
        if obs.clutch_engaged is not True:
            return 'clutches not engaged'
        return None

    def enter(self, ctx: PhaseContext, obs: Observation) -> None:
        ctx.trial.arm.grasp_on = True
        ctx.trial.search = None
        ctx.trial.request(ctx.robot.set_gripper_attached(True))

    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        trial, timeout_s = ctx.trial, ctx.config.grasp_timeout_s
        ctx.stop_base()
        if trial.search is None and obs.now_s - trial.phase_start_s > timeout_s:
            ctx.abort_trial(f'grasp timed out after {timeout_s:.1f} s'
                            + (f' waiting for {trial.waiting_for}' if trial.waiting_for else ''),
                            obs)
            return
        if trial.pending is not None:
            res = trial.take_result()
            if res is not None:
                ok, msg = res
                if ok:
                    trial.stamp_s = obs.now_s
                elif trial.search is None and not self._may_search(ctx, obs):
                    ctx.abort_trial(f'grasp failed: {msg}', obs)
                    return
                else:
                    trial.last_failure = msg     # no contact there: the search follows it up
        if trial.search is not None:
            self._tick_search(ctx, obs)
            return
        if trial.pending is None and not trial.last_failure:
            if obs.grasp_attached is True:    # the sensor confirms: no fixed wait
                ctx.enter_phase(Phase.DISENGAGE, obs)
                return
            trial.waiting_for = 'the grasp to settle'
            if obs.grasp_attached is None:    # no sensor: the settle time, then on
                if obs.now_s - trial.stamp_s >= ctx.config.grasp_settle_s:
                    ctx.enter_phase(Phase.DISENGAGE, obs)
                return
            if obs.now_s - trial.stamp_s < self._search_after_s(ctx):
                return
        elif obs.now_s - trial.phase_start_s < self._search_after_s(ctx):
            trial.waiting_for = 'the gripper to confirm attachment'
            return
        if self._may_search(ctx, obs):
            self._start_search(ctx, obs)
            return
        # the phase timeout ends this if the sensor never confirms
        trial.waiting_for = ('the gripper to confirm attachment' if trial.pending is not None
                             else 'the grasp sensor to confirm contact')

    def _search_after_s(self, ctx: PhaseContext) -> float:
        """A magnet aimed onto the plate may yet stick (settle time); one held in front of it
        sweeps in at once."""
        return 0.0 if ctx.config.grasp_search.standoff_m > 0.0 else ctx.config.grasp_settle_s

    def _may_search(self, ctx: PhaseContext, obs: Observation) -> bool:
        """A sensor says no contact, the plan can aim the arm, the clutches hold it."""
        return (ctx.config.grasp_search.enabled and ctx.trial.plan.arm_targets_at is not None
                and obs.grasp_attached is False and obs.clutch_engaged is True
                and obs.odom is not None)

    def _start_search(self, ctx: PhaseContext, obs: Observation) -> None:
        trial = ctx.trial
        trial.search = GraspSearch(ctx.config.grasp_search, start_s=obs.now_s,
                                   base_pose=obs.odom.pose)
        trial.notes.append('no contact at the estimated handle plate: guarded search')
        self._tick_search(ctx, obs)

    def _tick_search(self, ctx: PhaseContext, obs: Observation) -> None:
        cfg, trial, search = ctx.config, ctx.trial, ctx.trial.search
        if search.found_s is not None:
            # holding where the sensor confirmed; a request still in flight must land first
            if trial.pending is not None:
                trial.waiting_for = 'the gripper to confirm attachment'
                return
            trial.waiting_for = 'the arm to come to rest on the handle plate'
            if _arm_at_rest(trial, cfg, obs):
                trial.arm.moving = False
                ctx.enter_phase(Phase.DISENGAGE, obs)
            return
        if obs.clutch_engaged is not True:
            ctx.abort_trial('the arm must not move with a clutch open (/arm/clutch/engaged '
                            'is not true)', obs)
            return
        if obs.grasp_attached is True:
            self._hold_on_contact(ctx, obs)
            return
        search.record(obs.now_s, obs.joints or {})
        move = search.move
        if move is None or self._move_done(ctx, obs):
            move = self._send_next(ctx, obs)
            if move is None:
                refusal = f' (gripper: {trial.last_failure})' if trial.last_failure else ''
                ctx.abort_trial(f'grasp failed: {search.exhausted_reason()}{refusal}', obs)
                return
        trial.waiting_for = (f'the grasp sensor to confirm contact (search move '
                             f'{search.index + 1}/{len(search.moves)}: magnet to '
                             f'{move.across_m * 1000:+.0f} mm across, '
                             f'{move.into_m * 1000:+.0f} mm into the door)')

    def _move_done(self, ctx: PhaseContext, obs: Observation) -> bool:
        """The ramp's time is up and the joints are at its targets, or they have not got there
        `_SEARCH_BLOCKED_S` later (something in the way, the door or the stretched arm: on to
        the next point)."""
        search, targets = ctx.trial.search, ctx.trial.arm.targets or {}
        late_s = obs.now_s - search.sent_s - search.duration_s
        if late_s < 0.0:
            return False
        joints = obs.joints or {}
        return late_s >= _SEARCH_BLOCKED_S or all(
            known(joints.get(n)) and abs(joints[n] - t) <= _SEARCH_REACHED_RAD
            for n, t in targets.items())

    def _send_next(self, ctx: PhaseContext, obs: Observation) -> SearchMove | None:
        """Aim the arm at the next point of the pattern the arm can reach (None: exhausted)."""
        trial, search = ctx.trial, ctx.trial.search
        while (move := search.next_move(obs.now_s)) is not None:
            aimed = trial.plan.arm_targets_at(search.base_pose, (move.across_m, move.into_m))
            if aimed is None:
                continue                  # out of reach from here: the next point
            targets = dict(_grasp_targets(trial))
            targets.update(aimed)
            search.aimed(obs.joints or {}, aimed)
            ctx.robot.move_arm(dict(aimed), search.duration_s)   # the joints the aim moves
            trial.arm.targets = targets
            trial.arm.moving = True
            trial.arm.sent_s = obs.now_s
            return move
        return None

    def _hold_on_contact(self, ctx: PhaseContext, obs: Observation) -> None:
        """The sensor confirms: the arm back to where it was when the magnet stuck, and the
        rest of the trial works from the grasp the magnet found."""
        trial, search = ctx.trial, ctx.trial.search
        joints = search.joints_at(obs.now_s - search.config.contact_latency_s) or obs.joints or {}
        moved = search.to_joints or _grasp_targets(trial)
        hold = {n: joints[n] if known(joints.get(n)) else t for n, t in moved.items()}
        ctx.robot.move_arm(hold, ctx.config.reaim_min_duration_s)
        trial.arm.targets = {**_grasp_targets(trial), **hold}
        trial.arm.moving = True
        trial.arm.sent_s = obs.now_s
        trial.arm.rest_ref = None
        search.found_s = obs.now_s
        search.found_at_m = search.offset_at(joints)
        trial.plan = trial.plan.grasped_at(search.found_at_m)
        trial.strategy.plan = trial.plan
        across, into = search.found_at_m
        trial.notes.append(f'handle plate found by the search after '
                           f'{obs.now_s - search.start_s:.2f} s, {across * 1000:+.0f} mm across / '
                           f'{into * 1000:+.0f} mm into the door from where odometry put it')


class Disengage(PhaseHandler):
    """Retract the clutch pins: the two vertical joints turn passive."""

    phase = Phase.DISENGAGE

    def timeout_s(self, config: SequencerConfig) -> float:
        return config.disengage_timeout_s

    def precondition(self, trial: TrialState, config: SequencerConfig,
                     obs: Observation) -> str | None:
        return None if trial.arm.grasp_on else 'grasp not confirmed'

    def enter(self, ctx: PhaseContext, obs: Observation) -> None:
        ctx.trial.arm.clutch_opened = True
        ctx.trial.request(ctx.robot.set_clutch_engaged(False))

    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        trial = ctx.trial
        ctx.stop_base()
        lost = grasp_lost(obs.grasp_attached, 'while disengaging')
        if lost:
            ctx.abort_trial(lost, obs)
            return
        if trial.pending is not None:
            if not _answer_accepted(ctx, obs, 'the arm driver to retract the clutch pins',
                                    'disengaging the clutches failed'):
                return
        trial.waiting_for = 'the pin sensors to confirm disengagement'
        if obs.clutch_engaged is False:
            ctx.enter_phase(Phase.DRIVE_AWAY, obs)


class DriveAway(PhaseHandler):
    """Drive away from the grasp (the trial's DriveStrategy steers), estimating the opening,
    until the target is passed or the workspace ends; then brake to rest."""

    phase = Phase.DRIVE_AWAY

    def timeout_s(self, config: SequencerConfig) -> float:
        return config.drive_away_timeout_s

    def precondition(self, trial: TrialState, config: SequencerConfig,
                     obs: Observation) -> str | None:
        if obs.clutch_engaged is not False:
            return 'disengagement not confirmed (/arm/clutch/engaged is not false)'
        if not trial.arm.grasp_on:
            return 'grasp not confirmed'
        if obs.grasp_attached is False:
            return 'grasp lost (breakaway): the grasp sensor reports no contact'
        if not obs.odom_fresh(config.odom_timeout_s):
            return 'no fresh /odom'
        return None

    def enter(self, ctx: PhaseContext, obs: Observation) -> None:
        cfg, trial = ctx.config, ctx.trial
        trial.drive = DriveState(
            origin=obs.odom.pose, start_s=obs.now_s,
            braking=Braking(cfg.drive_accel_mps2, cfg.workspace_lookahead_s,
                            cfg.base_response_time_s, cfg.settled_speed_mps,
                            cfg.brake_timeout_s, cfg.workspace_margin_m,
                            cfg.workspace_creep_mps, cfg.workspace_settle_s),
            breakaway=BreakawayDetector(
                ProgressModel(cfg.base_response_time_s, cfg.progress_tolerance_m,
                              cfg.progress_tolerance_fraction),
                JointAgreement(cfg.breakaway_joint_tolerance_rad, cfg.breakaway_samples)))
        trial.opening = 0.0
        trial.strategy.start(obs.odom.pose)
        if obs.grasp_attached is None:
            trial.notes.append('no grasp sensor: a breakaway is detected only from progress '
                               'mismatch, visible joints or pins re-locking')

    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        trial, drive = ctx.trial, ctx.trial.drive
        plan, strategy, braking = trial.plan, trial.strategy, drive.braking
        motion = obs.odom.pose.relative_to(drive.origin)
        drive.path_m += math.hypot(motion.x_m - drive.last_motion.x_m,
                                   motion.y_m - drive.last_motion.y_m)
        drive.last_motion = motion
        travel = drive.path_m
        est = plan.estimate(motion)
        # where the base may be by now: odometry a late sample behind, at the commanded speed
        late_s = max(0.0, obs.odom_age_s)
        strategy.update(motion, travel, est, late_s)
        reach = Pose2D(motion.x_m + drive.speed_mps * late_s, motion.y_m, motion.yaw_rad)
        room = strategy.room_m(reach, travel)
        if est is None:
            # the estimate's chain is the planned grasp's; a drive planned to the limit of the
            # grasp the base took (room) goes on past where that chain ends, to its own limit
            if room is None:
                braking.begin(obs.now_s, f'the kinematics has no solution {travel:.3f} m into '
                                         'the drive (the arm cannot still hold the handle there)')
        else:
            trial.opening = est.opening
            trial.max_opening = max(trial.max_opening, est.opening)
            if drive.success_s is None and est.opening >= plan.success_target:
                drive.success_s = obs.now_s - drive.start_s
                drive.grasp_held_at_success = obs.grasp_attached is True
                braking.begin(obs.now_s, 'success target reached')
        late = late_s > ctx.config.odom_late_s
        breakaway = self._breakaway(trial, drive, obs, est, travel, dt_s, late)
        if breakaway:
            ctx.abort_trial(breakaway, obs)
            return
        if not braking.active:
            margin = (braking.stopping_margin_m(drive.speed_mps) if room is None
                      else braking.workspace_margin_m)
            why = strategy.limit_reason(motion if room is None else reach, travel, margin)
            if why:
                braking.begin(obs.now_s, why)
        limit = math.inf if room is None else braking.approach_speed_mps(room)
        speed = braking.next_speed_mps(drive.speed_mps, strategy.top_speed_mps(), dt_s, limit)
        # late odometry: no faster than now until the base link answers again (or is lost)
        drive.speed_mps = min(speed, drive.speed_mps) if late else speed
        ctx.robot.drive(drive.speed_mps, strategy.turn_rate_radps(drive.speed_mps, dt_s))
        if late:
            trial.waiting_for = 'odometry (late)'
            return
        if not braking.active:
            trial.waiting_for = 'the success target or the workspace limit'
            return
        trial.waiting_for = 'the base to stop'
        at_rest = braking.at_rest(drive.speed_mps, obs.odom.speed_mps)
        if at_rest or braking.timed_out(obs.now_s):
            if not at_rest:
                trial.notes.append(f'base still moving {obs.odom.speed_mps:.3f} m/s when '
                                   'braking timed out')
            drive.end_s = obs.now_s
            ctx.stop_base()
            ctx.enter_phase(Phase.RELEASE, obs)

    def _breakaway(self, trial: TrialState, drive: DriveState, obs: Observation,
                   est: DoorEstimate | None, travel_m: float, dt_s: float,
                   late: bool) -> str | None:
        odometry_current = not late and obs.active_source == 'autonomy'
        if not odometry_current:
            # A base link that went quiet, or a bridge that stopped following our commands
            # (source 'none': they reached it late), is no stall of the door: judge nothing by
            # the odometry meanwhile, and take up the drive from it once both are back.
            trial.rebase_progress = True
        elif trial.rebase_progress:
            if obs.odom.received_s < trial.resumed_s:
                odometry_current = False     # no odometry from after our stall yet
            else:
                # While we were stalled the base ran on (the bridge stopped it on its command
                # timeout) with nobody counting: take up the drive from where odometry says.
                trial.rebase_progress = False
                drive.speed_mps = max(0.0, obs.odom.speed_mps)
                drive.breakaway.progress.restart(travel_m, drive.speed_mps)
        return drive.breakaway.check(
            grasp_attached=obs.grasp_attached, clutch_engaged=obs.clutch_engaged,
            travel_m=travel_m, commanded_mps=drive.speed_mps, dt_s=dt_s,
            measured_joints_rad=obs.joints,
            expected_joints_rad=None if est is None else est.joints,
            odometry_current=odometry_current)


class Release(PhaseHandler):
    """Magnet off once the base is confirmed stopped (the grasp rule); the springs return the
    free joints."""

    phase = Phase.RELEASE

    def timeout_s(self, config: SequencerConfig) -> float:
        return config.release_timeout_s

    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        trial = ctx.trial
        ctx.stop_base()
        if not trial.arm.release_asked:
            if not trial.base_stopped(ctx.config, obs):
                trial.waiting_for = ('the base confirmed stopped before releasing the grasp ('
                                     f'{why_not_stopped(ctx.config, obs)})')
                return
            trial.arm.release_asked = True
            trial.request(ctx.robot.set_gripper_attached(False))
        if trial.pending is not None:
            if not _answer_accepted(ctx, obs, 'the gripper to release', 'release failed'):
                return
            trial.arm.grasp_on = False
            trial.stamp_s = obs.now_s
        # The arm driver's re-engage waits for the springs and the pins itself: with a grasp
        # sensor reporting the magnet off, it is asked at once, else after the settle time.
        trial.waiting_for = 'the springs to return the joints'
        if obs.grasp_attached is False or \
                obs.now_s - trial.stamp_s >= ctx.config.release_settle_s:
            ctx.enter_phase(Phase.REENGAGE, obs)


class Reengage(PhaseHandler):
    """Pins back in (retried while the driver refuses), confirmed by the pin sensors, while the
    base backs off: with the magnet off (the release confirmed it on a base at rest) it drives
    `backoff_m` further along its heading, shortened to what the plan says stays clear of the
    wall and of the object standing where it was let go. The free arm needs no command for
    either: its springs swing the joints back and the pins drop in as they align."""

    phase = Phase.REENGAGE

    def timeout_s(self, config: SequencerConfig) -> float:
        return config.reengage_timeout_s

    def enter(self, ctx: PhaseContext, obs: Observation) -> None:
        ctx.trial.request(ctx.robot.set_clutch_engaged(True))
        self._start_backoff(ctx, obs)

    def tick(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        trial = ctx.trial
        self._back_off(ctx, obs, dt_s)
        if trial.pending is not None:
            trial.waiting_for = 'the clutches to re-engage'
            res = trial.take_retried_result(obs.now_s)
            if res is None or not res[0]:
                return                     # a refusal is retried once reengage_retry_s passed
        if obs.clutch_engaged is True:
            trial.arm.clutch_opened = False
            if trial.backing_off:
                trial.waiting_for = 'the back-off to end with the base at rest'
                return
            ctx.finish_trial(*drive_outcome(trial), obs)
            return
        trial.waiting_for = ('the pin sensors to report locked'
                             + (f' (last refusal: {trial.last_failure})'
                                if trial.last_failure else ''))
        if trial.retry_due(obs.now_s, ctx.config.reengage_retry_s):
            trial.request(ctx.robot.set_clutch_engaged(True))

    def _start_backoff(self, ctx: PhaseContext, obs: Observation) -> None:
        cfg, trial = ctx.config, ctx.trial
        wanted = cfg.backoff_m
        if wanted <= 0.0:
            return
        if obs.grasp_attached is True or trial.arm.grasp_on:
            trial.notes.append('no back-off: the magnet is not confirmed off')
            return
        distance = wanted
        room = trial.plan.backoff_room
        if room is not None and trial.drive is not None:
            opening = trial.opening if trial.opening is not None else trial.max_opening
            distance = room(obs.odom.pose.relative_to(trial.drive.origin), opening, wanted)
            if distance < wanted:
                trial.notes.append(f'back-off shortened to {distance:.3f} m of {wanted:.3f} m '
                                   'to keep the base clear of the wall and the object')
        if distance <= 0.0:
            return
        trial.backoff = BackoffState(
            origin=obs.odom.pose, distance_m=distance,
            braking=Braking(cfg.drive_accel_mps2, cfg.workspace_lookahead_s,
                            cfg.base_response_time_s, cfg.settled_speed_mps,
                            cfg.brake_timeout_s, creep_mps=cfg.workspace_creep_mps))

    def _back_off(self, ctx: PhaseContext, obs: Observation, dt_s: float) -> None:
        """One tick of the back-off: toward `backoff_speed_mps`, planned to stop at its
        distance (to `BACKOFF_TOLERANCE_M`); braking at once if the grasp sensor reports
        contact. The base is held at rest once it is done (or when there is none)."""
        trial, cfg = ctx.trial, ctx.config
        backoff = trial.backoff
        if backoff is None or backoff.done:
            ctx.stop_base()
            return
        braking = backoff.braking
        driven = obs.odom.pose.distance_to(backoff.origin)
        if obs.grasp_attached is True and not braking.active:
            trial.notes.append(f'back-off stopped after {driven:.3f} m: the grasp sensor '
                               'reports contact')
            braking.begin(obs.now_s, 'grasp sensor reports contact')
        room = backoff.distance_m - driven
        if room <= BACKOFF_TOLERANCE_M:
            braking.begin(obs.now_s, 'backed off')
        speed = braking.next_speed_mps(backoff.speed_mps, cfg.backoff_speed_mps, dt_s,
                                       braking.approach_speed_mps(room))
        if obs.odom_age_s > cfg.odom_late_s:      # late odometry: no faster than now
            speed = min(speed, backoff.speed_mps)
        backoff.speed_mps = speed
        ctx.robot.drive(speed, 0.0)
        if braking.active and (braking.at_rest(speed, obs.odom.speed_mps)
                               or braking.timed_out(obs.now_s)):
            backoff.done = True
            backoff.driven_m = driven
            ctx.stop_base()


def drive_outcome(trial: TrialState) -> tuple[str, str]:
    """(outcome, reason) of a trial that ended without an abort."""
    plan, drive = trial.plan, trial.drive
    success_s = None if drive is None else drive.success_s
    if success_s is not None and drive.grasp_held_at_success:
        return 'success', f'estimate passed the target after {success_s:.2f} s of drive_away'
    if success_s is not None:
        # The estimate comes from odometry through the kinematics and assumes the grasp held;
        # without a contact sensor a breakaway is invisible, so never claim success.
        return 'unconfirmed', (
            f'estimate passed the target after {success_s:.2f} s of drive_away, but '
            'no grasp sensor confirmed the handle was still held: the door may not be open')
    reason = (drive.braking.reason if drive is not None else '') or 'the target was not reached'
    reason += (f'; max estimated opening {trial.max_opening:.4f} '
               f'{plan.opening_unit} < target {plan.success_target:.4f}')
    return 'failure', reason


PHASES: dict[Phase, PhaseHandler] = phase_table(
    [Approach(), PositionArm(), Grasp(), Disengage(), DriveAway(), Release(), Reengage()])
