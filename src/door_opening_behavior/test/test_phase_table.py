"""The phase and abort clean-up tables: a missing, doubled or misspelt handler is an error when
the table or the handler class is made, never a phase that silently does nothing; and the state
of one trial never leaks into the next."""

import pytest
from door_opener_fakes import TARGETS, FakeRobot, run

from door_opening_behavior.abort_cleanup import ABORT_STAGES
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.phases import PHASES, Grasp, PhaseHandler, phase_table
from door_opening_behavior.sequencer import (
    ACTIVE,
    DoorEstimate,
    Phase,
    Sequencer,
    SequencerConfig,
    TrialPlan,
)
from door_opening_behavior.trial_state import AbortStage


def test_the_wire_strings_of_the_phases():
    assert [p.value for p in Phase] == ['idle', 'approach', 'position_arm', 'grasp',
                                        'disengage', 'drive_away', 'release', 'reengage',
                                        'done', 'aborted']


def test_every_active_phase_has_its_handler_and_every_abort_stage_its_handler():
    assert set(PHASES) == set(ACTIVE)
    assert all(handler.phase is phase for phase, handler in PHASES.items())
    assert set(ABORT_STAGES) == set(AbortStage)


def test_a_missing_phase_handler_is_refused_when_the_sequencer_is_made():
    without_grasp = [h for h in PHASES.values() if h.phase is not Phase.GRASP]
    with pytest.raises(ValueError, match='no handler for phase grasp'):
        Sequencer(SequencerConfig(), phases=without_grasp)


def test_two_handlers_for_one_phase_are_refused():
    with pytest.raises(ValueError, match='two handlers for phase grasp'):
        phase_table([*PHASES.values(), Grasp()])


def test_a_handler_for_a_phase_that_is_not_active_is_refused():
    class Done(Grasp):
        phase = Phase.DONE
    with pytest.raises(ValueError, match='done is not an active phase'):
        phase_table([*PHASES.values(), Done()])


def test_a_misspelt_hook_is_refused_at_class_definition():
    with pytest.raises(TypeError, match='tik is not a phase hook'):
        class Misspelt(PhaseHandler):
            phase = Phase.GRASP

            def timeout_s(self, config):
                return 1.0

            def tik(self, ctx, obs, dt_s):
                pass


def test_a_handler_without_a_tick_cannot_be_made():
    class NoTick(PhaseHandler):
        phase = Phase.GRASP

        def timeout_s(self, config):
            return 1.0

        def _tick(self, ctx, obs, dt_s):     # a private helper is no hook
            pass
    with pytest.raises(TypeError, match='abstract'):
        NoTick()


def test_a_replacement_handler_runs_in_place_of_the_default():
    ticks = []

    class CountingGrasp(Grasp):
        def tick(self, ctx, obs, dt_s):
            ticks.append(obs.now_s)
            super().tick(ctx, obs, dt_s)
    handlers = [CountingGrasp() if h.phase is Phase.GRASP else h for h in PHASES.values()]
    robot = FakeRobot()
    seq = Sequencer(SequencerConfig(), phases=handlers)
    seq.setup(robot)
    assert seq.start(_plan(), robot.observe())[0]
    _, result = run(seq, robot)
    assert result.outcome == 'success' and ticks


def _plan(target: float = 1.2) -> TrialPlan:
    return TrialPlan(object_name='fake', opening_unit='rad', theta3_0_rad=0.3, gamma_rad=0.7,
                     grasp_pose=Pose2D(0.5, 0.2, 0.3), arm_targets=TARGETS,
                     success_target=target,
                     estimate=lambda m: DoorEstimate(opening=2.0 * m.x_m),
                     travel_ok=lambda s: s <= 1.0, limit_reason='fake limit')


def test_a_new_trial_starts_from_fresh_state():
    robot = FakeRobot()
    seq = Sequencer()
    seq.setup(robot)
    assert seq.start(_plan(), robot.observe())[0]
    run(seq, robot, until=lambda out: seq.trial.drive is not None
        and seq.trial.drive.success_s is not None)
    robot.clutch_engaged = True                    # pins re-lock after the target: breakaway
    _, first = run(seq, robot)
    assert first.outcome == 'aborted'
    assert any('no success is claimed' in n for n in first.notes)
    old = seq.trial
    ok, msg = seq.start(_plan(), robot.observe())
    assert ok, msg
    trial = seq.trial
    assert trial is not old
    assert trial.drive is None and trial.abort is None and trial.notes == []
    assert not trial.arm.grasp_on and not trial.arm.clutch_opened and trial.opening is None
    _, second = run(seq, robot, max_s=120.0)
    assert second.outcome == 'success', second
    assert second.notes == () and second.unresolved == () and second.aborted_in is None
