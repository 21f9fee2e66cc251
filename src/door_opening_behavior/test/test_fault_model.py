"""The trial's fault model on the fake robot: every abort names its first cause, and the grasp
rule (magnet off only once fresh odometry confirms the base stopped, never under an e-stop, held
without odometry) holds on every path."""

import dataclasses

import pytest
from door_opener_fakes import FakeRobot, run
from test_sequencer import make_plan, started

from door_opening_behavior.input_watch import InputHealth
from door_opening_behavior.sequencer import Phase, Sequencer, SequencerConfig

STOPPED_MPS = 0.02


def _until(phase):
    return lambda out: out.phase is phase


def driving(**cfg):
    """A trial 0.4 s into drive_away, the base moving."""
    seq, robot = started(robot=FakeRobot(base_lag_s=0.15), **cfg)
    run(seq, robot, until=_until(Phase.DRIVE_AWAY))
    run(seq, robot, max_s=0.4)
    assert seq.phase is Phase.DRIVE_AWAY and robot.v > 0.2
    return seq, robot


def released_only_when_stopped(robot):
    offs = [(t, v, w) for t, on, v, w in robot.gripper_log if not on]
    assert all(abs(v) < STOPPED_MPS and abs(w) < 0.05 for _, v, w in offs), offs
    return offs


def test_the_happy_path_releases_only_once_the_base_is_still():
    seq, robot = started(robot=FakeRobot(base_lag_s=0.3))
    _, result = run(seq, robot)
    assert result.outcome == 'success', result
    assert len(released_only_when_stopped(robot)) == 1


@pytest.mark.parametrize('fault,cause', [
    (InputHealth(base_link='lost base link: base_bridge: rflex: rFLEX port down: EIO'),
     'lost base link: base_bridge: rflex: rFLEX port down'),
    (InputHealth(arm_fault='CAN interface lost (arm_driver: CAN bus: interface lost)'),
     'CAN interface lost'),
    (InputHealth(arm_fault='arm module fault: wrist_yaw_joint module 13: not responding'),
     'arm module fault: wrist_yaw_joint module 13'),
])
def test_a_fault_in_drive_away_aborts_naming_it_and_releases_once_stopped(fault, cause):
    seq, robot = driving()
    robot.health = fault
    t_fault = robot.now_s
    out = seq.tick(robot.observe())
    assert out.phase is Phase.ABORTED and robot.cmd == (0.0, 0.0)
    _, result = run(seq, robot)
    assert result.reason.startswith(cause) and result.aborted_in == 'drive_away', result
    assert not robot.nonzero_commands_after(t_fault)
    offs = released_only_when_stopped(robot)
    assert offs and offs[0][0] > t_fault + 0.3        # the base needed time to stop
    assert robot.clutch_engaged and not robot.magnet


def test_lost_odometry_in_drive_away_is_a_lost_base_link_not_a_stall_and_the_grasp_holds():
    """The bridge killed mid-drive: /odom stops while the base runs on (on its controller's
    failsafe). No progress mismatch may be called on odometry that says nothing new."""
    seq, robot = driving(odom_timeout_s=1.0, abort_cleanup_timeout_s=2.0)
    robot.odom_alive = False
    robot.drive = lambda v, w: robot.cmd_log.append((robot.now_s, v, w))   # nobody listens
    frozen = seq.trial.drive
    _, result = run(seq, robot)
    assert result.reason.startswith('lost base link: odometry lost'), result
    assert result.aborted_in == 'drive_away' and frozen is seq.trial.drive
    assert ('gripper', False) not in robot.calls and robot.magnet
    assert 'gripper still attached (base not confirmed stopped)' in result.unresolved
    assert any('no odometry received' in n for n in result.notes), result.notes


def test_odometry_late_for_less_than_its_timeout_is_no_mismatch():
    """A bridge that pauses (/odom 0.6 s late, the base running on) is neither a stall nor a
    breakaway: the drive takes up from odometry once it answers again."""
    seq, robot = driving(odom_timeout_s=1.0, drive_speed_mps=1.0)
    frozen = robot.observe().odom
    for _ in range(30):
        robot.step(0.02)
        seq.tick(dataclasses.replace(robot.observe(), odom=frozen))
    assert seq.phase is Phase.DRIVE_AWAY
    # late (older than odom_late_s, 0.3 s) for the last 0.3 s: no faster than when it became so
    late = robot.cmd_log[-15:]
    assert max(v for _, v, _ in late) <= robot.cmd_log[-16][1] + 1e-9, late
    _, result = run(seq, robot)
    assert result.outcome == 'success', result


def test_the_arm_driver_gone_aborts_at_once_and_sends_it_nothing():
    seq, robot = driving()
    robot.health = InputHealth(arm_driver_gone='arm driver gone (no /joint_states for 0.50 s)')
    calls_before = len(robot.calls)
    seq.tick(robot.observe())
    _, result = run(seq, robot, max_s=1.0)
    assert result is not None and result.reason.startswith('arm driver gone'), result
    assert robot.calls[calls_before:] == []
    assert any('nothing sent' in u for u in result.unresolved), result.unresolved


def test_teleop_that_drives_on_after_taking_over_keeps_the_grasp():
    seq, robot = driving(abort_cleanup_timeout_s=1.5)
    robot.teleop_cmd = (0.3, 0.0)
    robot.active_source = 'teleop'
    _, result = run(seq, robot)
    assert result.reason.startswith('teleop took over the base'), result
    assert ('gripper', False) not in robot.calls
    assert 'gripper still attached (base not confirmed stopped)' in result.unresolved


def test_start_is_refused_while_the_teleop_hold_lasts():
    robot = FakeRobot(health=InputHealth(held_by='teleop', hold_left_s=1.2))
    seq = Sequencer(SequencerConfig())
    seq.setup(robot)
    ok, msg = seq.start(make_plan(), robot.observe())
    assert not ok and msg.startswith('base is held by teleop') and '1.2 s' in msg, msg
    assert robot.cmd_log == []


def test_start_is_refused_while_an_arm_fault_is_latched():
    robot = FakeRobot(health=InputHealth(arm_fault='CAN interface lost (x)'))
    seq = Sequencer(SequencerConfig())
    seq.setup(robot)
    ok, msg = seq.start(make_plan(), robot.observe())
    assert not ok and msg == 'not ready: CAN interface lost (x)', msg


def test_a_recorder_that_stops_is_noted_once_and_the_trial_goes_on():
    seq, robot = driving()
    robot.health = InputHealth(recorder='recorder stopped (trial_recorder silent for 3.0 s)')
    _, result = run(seq, robot)
    assert result.outcome == 'success', result
    notes = [n for n in result.notes if n.startswith('recorder stopped')]
    assert notes == ['recorder stopped (trial_recorder silent for 3.0 s) in drive_away']


def test_the_first_cause_is_kept_when_more_follow():
    seq, robot = driving()
    robot.health = InputHealth(arm_fault='CAN interface lost (x)')
    seq.tick(robot.observe())
    robot.health = InputHealth(arm_fault='CAN interface lost (x)',
                               base_link='lost base link: y')
    robot.e_stop = True
    _, result = run(seq, robot)
    assert result.reason == 'CAN interface lost (x)' and result.aborted_in == 'drive_away'


def test_an_arm_fault_in_position_arm_aborts_at_once_naming_it_not_a_timeout():
    seq, robot = started()
    run(seq, robot, until=_until(Phase.POSITION_ARM))
    robot.health = InputHealth(arm_fault='CAN interface lost (arm_driver: CAN bus: x)')
    t_fault = robot.now_s
    moving = seq.trial.arm.moving
    arm_cmds = len(robot.arm_cmd_log)
    _, result = run(seq, robot)
    assert result.reason.startswith('CAN interface lost'), result
    assert result.aborted_in == 'position_arm' and result.trial_s < t_fault + 1.0
    # a move in flight is halted; none is sent after the fault
    assert (('halt', None) in robot.calls) == moving
    assert len(robot.arm_cmd_log) == arm_cmds
    assert not any(c == ('clutch', False) or c == ('gripper', True) for c in robot.calls)


def test_a_bumper_stop_reported_by_the_bridge_aborts_at_once_naming_it():
    seq, robot = driving()
    robot.active_source = 'bumper'
    out = seq.tick(robot.observe())
    assert out.phase is Phase.ABORTED
    assert seq.trial.abort.reason.startswith('bumper took over the base'), seq.trial.abort


def test_a_bridge_that_drops_our_commands_for_a_moment_is_no_stall():
    """Our commands reach the bridge late (a loaded machine): it selects 'none' and stops the
    base for 0.8 s, then follows again. The progress model, which counted the commanded speed,
    must not call that a stall or breakaway."""
    seq, robot = driving(drive_speed_mps=1.0)
    robot.bridge_lost, robot.active_source = True, 'none'
    run(seq, robot, max_s=0.8)
    assert seq.phase is Phase.DRIVE_AWAY and abs(robot.v) < 0.2
    robot.bridge_lost = False
    _, result = run(seq, robot)
    assert result.outcome == 'success', result
