"""The abort clean-up: undo what the trial did, as far as it can, and list what it could not.

    drain -> release -> releasing -> settle -> reengage -> reengaging -> finish -> finished

Each stage has a handler that returns the stage to run next on the same tick, or None to wait
for the next tick. The base is commanded to zero on every tick; after `abort_cleanup_timeout_s`
the stages stop waiting and record what is left undone instead. The table is checked at import:
every stage has a handler.
"""

from __future__ import annotations

from collections.abc import Callable

from door_opening_behavior.trial_state import AbortStage, PhaseContext, why_not_stopped
from door_opening_behavior.trial_types import Observation

StageHandler = Callable[[PhaseContext, Observation, bool], AbortStage | None]


def _drain(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    """A request still in flight (say, magnet on) must land before we undo it; with the arm
    driver gone it never will."""
    trial = ctx.trial
    gone = obs.health.arm_driver_gone
    in_flight = trial.pending is not None and not trial.pending.done()
    if in_flight and not late and gone is None:
        return None
    if in_flight:
        trial.unresolved.append('a service call never answered'
                                + (f' ({gone})' if gone else ''))
    trial.pending = None
    if gone is not None and (trial.arm.grasp_on or trial.arm.clutch_opened):
        # calls to a driver that is gone hang until their timeout and change nothing
        trial.unresolved.append(f'magnet and clutches left as the arm driver last had them '
                                f'({gone}): nothing sent')
        return AbortStage.FINISH
    return AbortStage.RELEASE


def _release(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    """The grasp rule: let go only once fresh odometry confirms the base stopped, never under
    an e-stop; past the clean-up timeout the grasp is held and the result says why."""
    trial = ctx.trial
    if not trial.arm.grasp_on:
        return AbortStage.REENGAGE
    if obs.e_stop:
        # Everything holds still under an e-stop: letting go now would let the springs swing
        # free joints back and the door swing on.
        trial.notes.append('grasp held: the e-stop latches the robot in place')
        trial.unresolved.append('gripper still attached (held during e-stop)')
        return AbortStage.REENGAGE
    if not trial.base_stopped(ctx.config, obs):
        if not late:
            return None
        why = why_not_stopped(ctx.config, obs)
        trial.notes.append(f'grasp held: the base was never confirmed stopped ({why})')
        trial.unresolved.append('gripper still attached (base not confirmed stopped)')
        return AbortStage.REENGAGE
    trial.request(ctx.robot.set_gripper_attached(False))
    return AbortStage.RELEASING


def _releasing(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    trial = ctx.trial
    res = trial.take_result()
    if res is None and not late:
        return None
    if res is not None and res[0]:
        trial.arm.grasp_on = False
    else:
        trial.unresolved.append('gripper not released: ' + (res[1] if res else 'no answer'))
    trial.stamp_s = obs.now_s
    return AbortStage.SETTLE


def _settle(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    if obs.now_s - ctx.trial.stamp_s < ctx.config.release_settle_s and not late:
        return None
    return AbortStage.REENGAGE


def _reengage(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    trial = ctx.trial
    if obs.clutch_engaged is True and not trial.arm.clutch_opened:
        return AbortStage.FINISH
    if trial.arm.grasp_on and trial.arm.clutch_opened:
        held_by = 'the e-stop holds the grasp' if obs.e_stop else 'the grasp is held'
        trial.unresolved.append(f'clutches left open: {held_by}, and the pins lock only once '
                                'the joints are back')
        return AbortStage.FINISH
    trial.request(ctx.robot.set_clutch_engaged(True))
    trial.last_failure = ''
    return AbortStage.REENGAGING


def _reengaging(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    trial = ctx.trial
    trial.take_retried_result(obs.now_s)
    if obs.clutch_engaged is True and trial.pending is None:
        trial.arm.clutch_opened = False
        return AbortStage.FINISH
    if late:
        trial.unresolved.append('clutches not re-engaged: '
                                + (trial.last_failure or 'pin sensors never reported locked'))
        trial.pending = None
        return AbortStage.FINISH
    if trial.retry_due(obs.now_s, ctx.config.reengage_retry_s):
        trial.request(ctx.robot.set_clutch_engaged(True))
    return None


def _finish(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    ctx.stop_base()
    ctx.finish_trial('aborted', ctx.trial.abort.reason, obs)
    return AbortStage.FINISHED


def _finished(ctx: PhaseContext, obs: Observation, late: bool) -> AbortStage | None:
    return None


ABORT_STAGES: dict[AbortStage, StageHandler] = {
    AbortStage.DRAIN: _drain,
    AbortStage.RELEASE: _release,
    AbortStage.RELEASING: _releasing,
    AbortStage.SETTLE: _settle,
    AbortStage.REENGAGE: _reengage,
    AbortStage.REENGAGING: _reengaging,
    AbortStage.FINISH: _finish,
    AbortStage.FINISHED: _finished,
}
_missing = [s.value for s in AbortStage if s not in ABORT_STAGES]
if _missing:
    raise ValueError(f'no abort clean-up handler for stage {", ".join(_missing)}')


def tick_abort(ctx: PhaseContext, obs: Observation) -> None:
    """One tick of the clean-up: runs stages until one waits."""
    trial, abort = ctx.trial, ctx.trial.abort
    ctx.stop_base()
    late = obs.now_s - abort.start_s > ctx.config.abort_cleanup_timeout_s
    if abort.halt is not None and abort.halt.done():
        ok, msg = abort.halt.result()
        if not ok:
            trial.unresolved.append(f'arm halt refused: {msg}')
        abort.halt = None
    while (stage := ABORT_STAGES[abort.stage](ctx, obs, late)) is not None:
        abort.stage = stage
