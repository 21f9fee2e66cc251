"""The door-opening trial as a ROS-free state machine.

    idle -> approach -> position_arm -> grasp -> disengage -> drive_away -> release -> reengage
         -> done                                     (any active phase) -> aborted
    idle -> grasp -> ...                    (`start_from_grasp`: an operator placed the robot)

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
- The inputs are watched (`input_watch.py`, in `Observation.health`): a lost base link, the
  arm driver gone or an arm fault (CAN interface, module, I/O bridge) aborts any active phase
  on the tick it is seen, and the abort names that first cause; a recorder that stopped is
  noted in the result. A trial is refused while any of them, or the teleop hold, is in force.
- The grasp rule: the magnet is released only once odometry no older than `odom_late_s` has
  shown the base still for `stopped_dwell_s`, never while the e-stop latches; without fresh
  odometry the grasp is held, and the result says so. Late odometry (older than
  `odom_late_s`, not yet lost) is no stall either: the drive neither speeds up nor judges its
  progress by it.
- Aborting commands zero velocity at once and on every tick after, halts an arm move in
  flight, releases the grasp by the grasp rule, tries to re-engage the clutches (nothing is
  sent to an arm driver that is gone), and lists whatever it could not do in the result.
- Success is claimed only when the kinematic estimate passed the target during a drive-away
  that finished without an abort. Any abort reports `aborted`, never success.
- The grasp: with a grasp-contact sensor (`Observation.grasp_attached` not None) the grasp
  must be confirmed by it, and contact lost during disengage or drive_away aborts at once with
  `grasp lost (breakaway)`. Without one, a released magnet is noticed only indirectly (progress
  mismatch, joints the driver can still see, pins re-locking), which a free-rolling base after a
  clean release can defeat; the result says so in its notes.

The parts: the data types in `trial_types.py`; one trial's state in `trial_state.py` (fresh per
trial); the phases, one handler class each, in `phases.py`; the abort clean-up stages in
`abort_cleanup.py`; how the base drives away in `drive_strategy.py` (straight line, course
correction), with `braking.py` and `breakaway.py`; the inputs' liveness in `input_watch.py`
(the node feeds it). This module is the engine: start, abort,
the tick with the rules every phase shares (external stops, input faults, timeouts, stalls),
and the result.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from door_opening_behavior.abort_cleanup import tick_abort
from door_opening_behavior.approach import wrap_angle
from door_opening_behavior.drive_strategy import drive_strategy_for, drive_strategy_name
from door_opening_behavior.phases import PHASES, PhaseHandler, phase_table
from door_opening_behavior.trial_state import AbortStage, AbortState, TrialState
from door_opening_behavior.trial_types import (
    ACTIVE,
    HELD_BY_OTHERS,
    HOLDS_BASE,
    MOVES_BASE,
    CourseStep,
    DoorEstimate,
    Observation,
    OdomSample,
    Phase,
    Request,
    RobotInterface,
    SequencerConfig,
    TickOutput,
    TrialPlan,
    TrialResult,
)

__all__ = ['ACTIVE', 'HELD_BY_OTHERS', 'HOLDS_BASE', 'MOVES_BASE', 'CourseStep', 'DoorEstimate',
           'Observation', 'OdomSample', 'Phase', 'Request', 'RobotInterface', 'Sequencer',
           'SequencerConfig', 'TickOutput', 'TrialPlan', 'TrialResult']

_STALL_NOTE = 'this process stalled'


class Sequencer:
    """One trial at a time; see the module docstring. The phase handlers and the abort
    clean-up act on it as a `trial_state.PhaseContext`.

    `phases`: the phase handlers to run (default `phases.PHASES`), refused unless every active
    phase has exactly one. The drive strategy is the one `config` names, refused if unknown.
    """

    def __init__(self, config: SequencerConfig | None = None,
                 phases: Iterable[PhaseHandler] | None = None) -> None:
        self.config = config or SequencerConfig()
        drive_strategy_for(self.config)         # an unknown name fails here, not at a start
        self._phases = PHASES if phases is None else phase_table(phases)
        self._robot: RobotInterface | None = None
        self._trial: TrialState | None = None
        self._last_tick_s: float | None = None
        self.phase = Phase.IDLE
        self.last_result: TrialResult | None = None
        self.stalls = 0                  # ticks that came after a stall of this process
        self.stall_gap_s = 0.0           # the last stall's gap between ticks

    def setup(self, robot: RobotInterface) -> None:
        self._robot = robot

    @property
    def robot(self) -> RobotInterface:
        return self._require_robot()

    def _require_robot(self) -> RobotInterface:
        if self._robot is None:
            raise RuntimeError('Sequencer.setup(robot) was not called')
        return self._robot

    @property
    def trial(self) -> TrialState:
        """The running trial's state, or the last one's once it ended."""
        if self._trial is None:
            raise RuntimeError('no trial started')
        return self._trial

    @property
    def busy(self) -> bool:
        return self.phase in ACTIVE or (self.phase is Phase.ABORTED
                                        and self.trial.abort.stage is not AbortStage.FINISHED)

    @property
    def opening(self) -> float | None:
        return None if self._trial is None else self._trial.opening

    # -- commands from outside -----------------------------------------------------------------
    def refusal(self, obs: Observation) -> str | None:
        """Why no trial may start now whatever its plan (one runs, e-stop, base held), or None."""
        self._require_robot()
        if self.busy:
            return f'a trial is running (phase {self.phase.value})'
        if obs.e_stop:
            return 'e-stop is active'
        if obs.active_source in HELD_BY_OTHERS:
            return f'base is held by {obs.active_source}'
        health = obs.health
        if health.held_by is not None:
            return (f'base is held by {health.held_by}: the {health.held_by} hold keeps '
                    f'autonomy out for {health.hold_left_s:.1f} s more')
        if health.trial_fault is not None:
            return f'not ready: {health.trial_fault}'
        return None

    def start(self, plan: TrialPlan, obs: Observation) -> tuple[bool, str]:
        """Begin a trial with the approach; refused (False, why) while one runs or the robot is
        not ours."""
        return self._begin(plan, obs, Phase.APPROACH)

    def start_from_grasp(self, plan: TrialPlan, obs: Observation) -> tuple[bool, str]:
        """Begin a trial from a grasp an operator made: the base stands at `plan.grasp_pose`,
        the arm at `plan.arm_targets` with the magnet on the plate, so there is no approach and
        no position_arm. It begins with grasp, which switches the magnet on (it may be off) and
        waits for the driver and the grasp sensor to confirm it, then goes on as any trial."""
        return self._begin(plan, obs, Phase.GRASP)

    def _begin(self, plan: TrialPlan, obs: Observation, first: Phase) -> tuple[bool, str]:
        strategy = drive_strategy_for(self.config, plan)
        refusal = self.refusal(obs) or strategy.refuses(plan)
        if refusal:
            return False, refusal
        trial = TrialState(plan=plan, strategy=strategy(plan, self.config),
                           start_s=obs.now_s, started_from=first)
        problem = (self._phases[first].precondition(trial, self.config, obs)
                   if first is Phase.APPROACH else self._grasp_start_problem(trial, obs))
        if problem:
            return False, f'not ready: {problem}'
        self._trial = trial
        self.last_result = None
        self._last_tick_s = obs.now_s
        trial.hold.asked_s = obs.now_s
        self.enter_phase(first, obs)
        how = 'trial started' + (' from the grasp' if first is Phase.GRASP else '')
        return True, (f'{how}: {plan.object_name}, theta3_0 '
                      f'{math.degrees(plan.theta3_0_rad):.1f} deg, gamma '
                      f'{math.degrees(plan.gamma_rad):.1f} deg ({plan.planned_by})')

    def _grasp_start_problem(self, trial: TrialState, obs: Observation) -> str | None:
        """Why a trial cannot begin at grasp now: odometry, the base where the plan has it
        (within the approach's tolerances), and the grasp phase's own precondition."""
        cfg, grasp = self.config, trial.plan.grasp_pose
        if not obs.odom_fresh(cfg.odom_timeout_s):
            return 'no fresh /odom'
        off_m = obs.odom.pose.distance_to(grasp)
        off_rad = abs(wrap_angle(obs.odom.pose.yaw_rad - grasp.yaw_rad))
        if (off_m > cfg.approach.position_tolerance_m
                or off_rad > cfg.approach.heading_tolerance_rad):
            return (f'the base is {off_m:.3f} m, {math.degrees(off_rad):.1f} deg from the pose '
                    'the plan was made for')
        return self._phases[Phase.GRASP].precondition(trial, cfg, obs)

    def request_abort(self, reason: str, obs: Observation) -> tuple[bool, str]:
        if not self.busy:
            return False, f'no trial running (phase {self.phase.value})'
        if self.phase is Phase.ABORTED:
            return True, 'already aborting'
        self.abort_trial(reason, obs)
        return True, f'aborting: {reason}'

    # -- the tick ------------------------------------------------------------------------------
    def tick(self, obs: Observation) -> TickOutput:
        robot = self.robot
        now = obs.now_s
        gap = 0.0 if self._last_tick_s is None else max(0.0, now - self._last_tick_s)
        dt = min(0.2, gap)
        self._last_tick_s = now
        finished_before = self.last_result
        if self.phase in ACTIVE and gap > self.config.odom_timeout_s / 2:
            self._note_stall(gap, now)
        if self.busy:
            self._note_recorder(obs)
        if self.phase is Phase.ABORTED and self.busy:
            tick_abort(self, obs)
        elif self.phase in ACTIVE:
            self._tick_phase(self._phases[self.phase], obs, dt)
        elif (self._trial is not None and self._trial.finished_s is not None
              and now - self._trial.finished_s < self.config.stop_hold_s):
            robot.drive(0.0, 0.0)      # a few trailing zeros so the last word is "stop"
        new_result = self.last_result if self.last_result is not finished_before else None
        return TickOutput(self.phase, self.opening, new_result)

    def _tick_phase(self, handler: PhaseHandler, obs: Observation, dt: float) -> None:
        trial = self.trial
        reason = self._external_stop(obs)
        timeout_s = handler.timeout_s(self.config)
        if reason is None and obs.now_s - trial.phase_start_s > timeout_s:
            reason = (f'{self.phase.value} timed out after {timeout_s:.1f} s'
                      + (f' waiting for {trial.waiting_for}' if trial.waiting_for else ''))
        if reason is not None:
            self.abort_trial(reason, obs)
        elif not obs.odom_fresh(self.config.odom_timeout_s) and not self._odom_lost(obs):
            # stale only because we stalled: act on nothing until the callbacks catch up
            if self._holds_base():
                self.stop_base()
        else:
            handler.tick(self, obs, dt)

    def _external_stop(self, obs: Observation) -> str | None:
        """Reasons to abort that come from outside the trial: e-stop, teleop, lost odometry."""
        cfg, hold = self.config, self.trial.hold
        if obs.e_stop:
            return 'e-stop active'
        if obs.health.trial_fault is not None:
            return obs.health.trial_fault
        if self._holds_base():
            src = obs.active_source
            if src == 'autonomy':
                hold.seen_autonomy = True
                hold.source_lost_s = None
            elif src in HELD_BY_OTHERS:
                return f'{src} took over the base (active source {src!r})'
            elif hold.seen_autonomy:
                # 'none': the bridge saw no fresh command from us for its timeout (a stalled
                # tick on a loaded machine); nobody else holds the base. Abort only if it lasts.
                if hold.source_lost_s is None:
                    hold.source_lost_s = obs.now_s
                if obs.now_s - hold.source_lost_s > cfg.source_grace_s:
                    return (f'base active source is {src!r}, no longer autonomy, for '
                            f'{cfg.source_grace_s:.1f} s')
            elif hold.asked_s is not None and obs.now_s - hold.asked_s > cfg.source_grace_s:
                return (f'base bridge did not select autonomy within {cfg.source_grace_s:.1f} s '
                        f'(active source {src!r})')
        needs_odom = (self.phase in MOVES_BASE or self.trial.backing_off
                      or (self.phase is Phase.RELEASE and self.trial.arm.grasp_on))
        if needs_odom and self._odom_lost(obs):
            last = ('none received' if obs.odom is None
                    else f'last {obs.odom_age_s:.2f} s ago')
            return (f'lost base link: odometry lost (no /odom within '
                    f'{cfg.odom_timeout_s:.2f} s; {last})')
        return None

    def _holds_base(self) -> bool:
        """The phase owns the base: it commands it and expects source `autonomy` (reengage
        while it backs off)."""
        return self.phase in HOLDS_BASE or self.trial.backing_off

    def _odom_lost(self, obs: Observation) -> bool:
        """Stale, and for longer than the timeout since this process last resumed from a stall.

        While this process is stalled it takes no messages; the node's executor then runs the
        tick timer before the odometry callbacks queued behind the stall, so the first ticks
        after it see an old sample that says nothing about the base bridge. Odometry gets the
        full timeout again from the moment we could listen (the tick holds the base meanwhile).
        """
        timeout_s = self.config.odom_timeout_s
        return not obs.odom_fresh(timeout_s) and obs.now_s - self.trial.resumed_s > timeout_s

    def _note_recorder(self, obs: Observation) -> None:
        """A recorder that stopped is noted once, not a reason to abort: the drive is safer
        finished (or aborted for its own reasons) than cut short for a missing record."""
        trial = self.trial
        if obs.health.recorder is not None and not trial.recorder_noted:
            trial.recorder_noted = True
            trial.notes.append(f'{obs.health.recorder} in {self.phase.value}')

    def _note_stall(self, gap_s: float, now_s: float) -> None:
        trial = self.trial
        self.stalls += 1
        self.stall_gap_s = gap_s
        trial.resumed_s = now_s
        trial.rebase_progress = True
        if sum(n.startswith(_STALL_NOTE) for n in trial.notes) < 3:   # the node logs them all
            trial.notes.append(f'{_STALL_NOTE} {gap_s:.2f} s between ticks in '
                               f'{self.phase.value}')

    # -- PhaseContext: what the phase handlers and the abort clean-up do -------------------------
    def stop_base(self) -> None:
        self.robot.drive(0.0, 0.0)

    def enter_phase(self, phase: Phase, obs: Observation) -> None:
        handler, trial = self._phases[phase], self.trial
        problem = handler.precondition(trial, self.config, obs)
        if problem:
            self.abort_trial(f'precondition of {phase.value} failed: {problem}', obs)
            return
        self.phase = phase
        trial.phase_start_s = obs.now_s
        trial.stamp_s = obs.now_s
        trial.waiting_for = ''
        trial.last_failure = ''
        handler.enter(self, obs)

    def abort_trial(self, reason: str, obs: Observation) -> None:
        if self.phase is Phase.ABORTED:
            return
        trial, robot = self.trial, self.robot
        self.stop_base()
        trial.abort = AbortState(reason=reason, aborted_in=self.phase, start_s=obs.now_s)
        self.phase = Phase.ABORTED
        drive = trial.drive
        if drive is not None and drive.end_s is None:
            drive.end_s = obs.now_s
        if drive is not None and drive.success_s is not None:
            trial.notes.append(f'estimate had passed the target at {drive.success_s:.2f} s, '
                               'but the trial aborted, so no success is claimed')
        if trial.arm.moving:
            trial.abort.halt = robot.halt_arm()
            trial.arm.moving = False
        tick_abort(self, obs)

    def finish_trial(self, outcome: str, reason: str, obs: Observation) -> None:
        trial = self.trial
        if self.phase is not Phase.ABORTED:
            self.phase = Phase.DONE
        trial.finished_s = obs.now_s
        drive = trial.drive
        drive_s = None if drive is None else (drive.end_s or obs.now_s) - drive.start_s
        plan = trial.plan
        self.last_result = TrialResult(
            outcome=outcome, reason=reason, max_opening=trial.max_opening,
            opening_unit=plan.opening_unit, success_target=plan.success_target,
            time_to_success_s=drive.success_s if outcome == 'success' else None,
            drive_away_s=drive_s, trial_s=obs.now_s - trial.start_s,
            aborted_in=trial.abort.aborted_in.value if trial.abort else None,
            started_from=trial.started_from.value,
            unresolved=tuple(trial.unresolved), notes=tuple(trial.notes), plan=plan,
            drive_strategy=drive_strategy_name(self.config, plan))
