"""The ROS-free sequencer on an in-process fake robot and a fake clock.

The fake robot (tests/door_opener_fakes.py) stands in for the arm driver and base bridge
processes; the estimate is a plain callable (opening proportional to travel), so these tests
pin the state machine itself: order of phases, preconditions, timeouts, every abort path,
teleop/e-stop yielding and the no-false-success rule.
"""

import dataclasses
import math

import pytest
from door_opener_fakes import TARGETS, FakeRobot, run

from door_opening_behavior.approach import Pose2D, SmoothApproach
from door_opening_behavior.input_watch import InputHealth
from door_opening_behavior.phases import BACKOFF_TOLERANCE_M
from door_opening_behavior.sequencer import (
    CourseStep,
    DoorEstimate,
    Observation,
    Phase,
    Sequencer,
    SequencerConfig,
    TrialPlan,
)

RAD_PER_M = 2.0          # fake door: opening = 2 rad per metre of travel


def make_plan(*, end_m: float = 1.0, target: float = 1.2, grasp=None,
              joint_expect=None) -> TrialPlan:
    def estimate(motion: Pose2D):
        if motion.x_m > end_m + 0.6:
            return None
        joints = joint_expect(motion) if joint_expect else {}
        return DoorEstimate(opening=RAD_PER_M * motion.x_m, joints=joints)
    grasp = grasp or Pose2D(0.5, 0.2, 0.3)
    return TrialPlan(object_name='fake', opening_unit='rad', theta3_0_rad=0.3, gamma_rad=0.7,
                     grasp_pose=grasp, arm_targets=TARGETS, success_target=target,
                     estimate=estimate, travel_ok=lambda s: s <= end_m,
                     predicted_max_opening=RAD_PER_M * end_m, limit_reason='fake limit')


def started(robot=None, plan=None, **cfg):
    robot = robot or FakeRobot()
    seq = Sequencer(SequencerConfig(**cfg))
    seq.setup(robot)
    ok, msg = seq.start(plan or make_plan(), robot.observe())
    assert ok, msg
    return seq, robot


def phases_seen(outputs):
    seen = []
    for _, out in outputs:
        if not seen or seen[-1] != out.phase:
            seen.append(out.phase)
    return seen


def test_happy_path_runs_every_phase_in_order_and_succeeds():
    seq, robot = started()
    outputs, result = run(seq, robot)
    assert phases_seen(outputs) == [Phase.APPROACH, Phase.POSITION_ARM, Phase.GRASP,
                                    Phase.DISENGAGE, Phase.DRIVE_AWAY, Phase.RELEASE,
                                    Phase.REENGAGE, Phase.DONE]
    assert result.outcome == 'success', result
    assert result.max_opening >= 1.2
    # Accelerating at 1 m/s^2 to 0.6 m takes ~1.1 s (plus a tick or two of latency).
    assert 1.0 < result.time_to_success_s < 1.3
    assert robot.cmd == (0.0, 0.0) and robot.clutch_engaged and not robot.magnet
    # out to the grasp angles at the pre-grasp waypoint; position_arm finds it there (no
    # re-aim in this plan) and does not move it again
    assert robot.arm_cmd_log == [TARGETS]
    assert [c for c in robot.calls if c[0] != 'halt'] == [
        ('gripper', True), ('clutch', False), ('gripper', False), ('clutch', True)]
    kv = result.key_values()
    assert kv['outcome'] == 'success' and float(kv['time_to_success_s']) > 0
    assert kv['drive_strategy'] == 'straight'


def test_drive_respects_speed_and_acceleration_limits():
    seq, robot = started(drive_speed_mps=0.5, drive_accel_mps2=0.5)
    run(seq, robot)
    drive = [c for c in robot.cmd_log]
    speeds = [v for _, v, _ in drive]
    assert max(speeds) <= 0.5 + 1e-9
    for (t0, v0, _), (t1, v1, _) in zip(drive, drive[1:]):
        if t1 > t0 and seq.last_result is not None:
            assert abs(v1 - v0) <= 0.5 * (t1 - t0) + 0.3 * 0.02 + 1e-6 or v1 == 0.0


@pytest.mark.parametrize('speed,accel', [(1.5, 1.0), (1.0, 0.0), (float('nan'), 1.0)])
def test_config_rejects_unsafe_drive_limits(speed, accel):
    with pytest.raises(ValueError):
        SequencerConfig(drive_speed_mps=speed, drive_accel_mps2=accel)


def test_workspace_limit_ends_in_failure_never_success():
    seq, robot = started(plan=make_plan(end_m=0.4, target=1.2))
    outputs, result = run(seq, robot)
    assert result.outcome == 'failure'
    assert 'kinematic limit' in result.reason and 'fake limit' in result.reason
    assert result.max_opening < 1.2 and result.time_to_success_s is None
    assert robot.cmd == (0.0, 0.0) and robot.clutch_engaged and not robot.magnet
    # It braked so as to stop near the limit, not a metre beyond it.
    assert robot.pose.relative_to(seq.trial.drive.origin).x_m < 0.4 + 0.1


def _passed_target(seq):
    return seq.trial.drive is not None and seq.trial.drive.success_s is not None


def _until_phase(phase):
    return lambda out: out.phase is phase


def _assert_safe_end(robot, result, reason_part):
    assert result is not None and result.outcome == 'aborted'
    assert reason_part in result.reason, result.reason
    assert robot.cmd == (0.0, 0.0)
    assert robot.cmd_log[-1][1:] == (0.0, 0.0)


@pytest.mark.parametrize('taker', ['teleop', 'joystick'])
def test_teleop_during_drive_away_stops_commands_at_once_and_aborts(taker):
    """/teleop/cmd_vel, or the rFLEX's own joystick (base bridge source 'joystick')."""
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    run(seq, robot, max_s=0.5)
    assert seq.phase is Phase.DRIVE_AWAY and robot.cmd[0] > 0.2
    robot.active_source = taker
    t_switch = robot.now_s
    outputs, result = run(seq, robot)
    _assert_safe_end(robot, result, taker)
    assert robot.nonzero_commands_after(t_switch - 1e-9) == []
    assert result.aborted_in == 'drive_away'
    assert robot.clutch_engaged and not robot.magnet   # released, then re-engaged
    assert 'aborted' == outputs[0][1].phase.value


def test_e_stop_during_drive_away_aborts_within_one_tick():
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    run(seq, robot, max_s=0.3)
    robot.e_stop = True
    t_stop = robot.now_s
    out = seq.tick(robot.observe())
    assert out.phase is Phase.ABORTED
    assert robot.cmd == (0.0, 0.0)
    outputs, result = run(seq, robot)
    assert robot.nonzero_commands_after(t_stop - 1e-9) == []
    assert 'e-stop' in result.reason and result.outcome == 'aborted'


def test_e_stop_with_rigid_arm_holds_the_grasp_and_reports_it():
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.GRASP))
    run(seq, robot, until=lambda o: robot.magnet)
    robot.e_stop = True
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and result.aborted_in == 'grasp'
    assert robot.magnet, 'grasp held while the e-stop latches a rigid arm'
    assert any('gripper still attached' in u for u in result.unresolved)


def test_e_stop_after_the_release_names_the_refused_reengage_unresolved():
    """Grasp released, pins still out when the e-stop latches: the arm driver refuses to
    re-engage, so the clean-up retries until its timeout and names the refusal. (Without a
    grasp sensor the release waits out its settle time with the magnet off and the pins out;
    with one, re-engaging begins as soon as it reads the magnet off.)"""
    seq, robot = started(robot=FakeRobot(grasp_sensor=False))
    run(seq, robot, until=_until_phase(Phase.RELEASE))
    run(seq, robot, until=lambda out: not robot.magnet)
    run(seq, robot, max_s=0.1)
    assert seq.phase is Phase.RELEASE and not robot.clutch_engaged
    robot.e_stop = True
    t_stop = robot.now_s
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and 'e-stop' in result.reason
    assert robot.now_s - t_stop <= seq.config.abort_cleanup_timeout_s + 0.5
    assert any(u.startswith('clutches not re-engaged: e-stop is latched')
               for u in result.unresolved), result.unresolved
    assert not robot.clutch_engaged and not robot.magnet
    assert robot.nonzero_commands_after(t_stop - 1e-9) == []


def test_base_source_none_after_autonomy_aborts_once_it_lasts():
    seq, robot = started()
    run(seq, robot, max_s=0.3)
    assert robot.active_source == 'autonomy'
    robot.active_source, robot.bridge_lost = 'none', True
    t_lost = robot.now_s
    _, result = run(seq, robot)
    assert 'no longer autonomy' in result.reason
    assert robot.now_s - t_lost > seq.config.source_grace_s


def test_a_blip_of_source_none_does_not_abort():
    """One stalled tick lets the bridge's command timeout report 'none' for a moment."""
    seq, robot = started()
    run(seq, robot, max_s=0.3)
    robot.active_source = 'none'        # the next command re-selects autonomy
    _, result = run(seq, robot)
    assert result.outcome == 'success', result


def test_base_never_selecting_autonomy_aborts_after_the_grace():
    robot = FakeRobot()
    robot.drive = lambda v, w: robot.cmd_log.append((robot.now_s, v, w))  # bridge ignores us
    seq, _ = started(robot=robot)
    _, result = run(seq, robot)
    assert 'did not select autonomy' in result.reason
    assert result.trial_s < 3.0


def test_odometry_loss_while_driving_aborts():
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    robot.odom_alive = False
    _, result = run(seq, robot)
    assert 'odometry lost' in result.reason and robot.cmd == (0.0, 0.0)


def _stall_own_process(seq, robot, stall_s):
    """This process takes nothing for `stall_s` (the bridge stops the base on its command
    timeout meanwhile); the first tick after it sees the sample from before the stall, as the
    executor runs the tick timer before the callbacks queued behind the stall."""
    before = robot.observe().odom
    robot.active_source = 'none'
    robot.step(stall_s)
    return seq.tick(dataclasses.replace(robot.observe(), odom=before))


@pytest.mark.parametrize('phase', [Phase.APPROACH, Phase.DRIVE_AWAY])
def test_a_stall_of_this_process_is_not_taken_for_lost_odometry(phase):
    seq, robot = started()
    run(seq, robot, until=_until_phase(phase))
    run(seq, robot, max_s=0.2)
    out = _stall_own_process(seq, robot, 0.7)
    assert out.phase is phase and robot.cmd == (0.0, 0.0)    # held, not acted on stale odom
    _, result = run(seq, robot)
    assert result.outcome == 'success', result
    assert seq.stalls == 1 and any('stalled 0.7' in n for n in result.notes), result.notes


def test_a_stall_mid_drive_takes_up_the_drive_from_odometry():
    """The base runs on while this process is stalled (here 0.5 s at speed, as the bridge's
    command timeout plus the controller's ramp-down let it), so the progress model, which
    counts only what it commanded, would call the uncounted travel a breakaway."""
    seq, robot = started(robot=FakeRobot(base_lag_s=0.2), plan=make_plan(end_m=3.0, target=4.0),
                         drive_speed_mps=1.0)
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    run(seq, robot, max_s=0.8)
    before = robot.observe().odom
    for _ in range(25):                 # 0.5 s on the last command, unseen by the sequencer
        robot.step(0.02)
    robot.active_source = 'none'
    for _ in range(15):
        robot.step(0.02)
    seq.tick(dataclasses.replace(robot.observe(), odom=before))
    _, result = run(seq, robot)
    assert result.outcome == 'success', result


def test_odometry_that_stays_stale_after_a_stall_aborts_one_timeout_later():
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    _stall_own_process(seq, robot, 0.7)
    t_resumed = robot.now_s
    robot.odom_alive = False
    run(seq, robot, until=_until_phase(Phase.ABORTED))
    assert 0.5 <= robot.now_s - t_resumed <= 0.55
    _, result = run(seq, robot)
    assert 'odometry lost' in result.reason and robot.cmd == (0.0, 0.0)
    assert not robot.nonzero_commands_after(t_resumed)


def test_frozen_odometry_without_a_stall_aborts_after_the_timeout():
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    frozen = robot.observe().odom
    t_frozen = robot.now_s
    while seq.phase is not Phase.ABORTED and robot.now_s - t_frozen < 2.0:
        robot.step(0.02)
        seq.tick(dataclasses.replace(robot.observe(), odom=frozen))
    reason = seq.trial.abort.reason
    assert reason.startswith('lost base link: odometry lost') and 'last 0.5' in reason, reason
    assert seq.stalls == 0
    # no fresh odometry, so the base is never confirmed stopped: the grasp is held
    while seq.last_result is None and robot.now_s - t_frozen < 15.0:
        robot.step(0.02)
        seq.tick(dataclasses.replace(robot.observe(), odom=frozen))
    result = seq.last_result
    assert result.reason == reason and result.aborted_in == 'drive_away', result
    assert ('gripper', False) not in robot.calls and robot.magnet
    assert any(n.startswith('grasp held: the base was never confirmed stopped (no fresh '
                            'odometry') for n in result.notes), result.notes
    assert 'gripper still attached (base not confirmed stopped)' in result.unresolved


def test_stall_is_detected_from_progress_mismatch():
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    real_step = robot.step

    def stuck_step(dt):        # the wheels turn, the base does not move (jammed door)
        pose = robot.pose
        real_step(dt)
        robot.pose = pose
    robot.step = stuck_step
    _, result = run(seq, robot)
    assert 'progress mismatch' in result.reason
    assert result.outcome == 'aborted'


def test_breakaway_from_joint_disagreement():
    expect = lambda motion: {'wrist_yaw_joint': 0.3 + motion.x_m}  # noqa: E731
    seq, robot = started(plan=make_plan(joint_expect=expect))
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    run(seq, robot, max_s=0.3)
    # The joint-side angle becomes visible and has sprung back to the lock angle.
    robot.joint_override = {'wrist_yaw_joint': 0.3}
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and 'breakaway' in result.reason


def test_breakaway_from_pins_relocking():
    seq, robot = started()
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    run(seq, robot, max_s=0.2)
    robot.clutch_engaged = True
    _, result = run(seq, robot)
    assert 'breakaway' in result.reason and 'pins' in result.reason


def test_breakaway_after_the_target_is_never_reported_as_success():
    seq, robot = started()
    run(seq, robot, until=lambda o: _passed_target(seq))
    robot.clutch_engaged = True       # grasp lost while braking
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and not result.success
    assert result.time_to_success_s is None
    assert any('no success is claimed' in n for n in result.notes)


def test_abort_service_during_position_arm_halts_the_arm():
    reaimed = {**TARGETS, 'base_yaw_joint': TARGETS['base_yaw_joint'] + 0.1}
    plan = dataclasses.replace(make_plan(), arm_targets_at=lambda base: reaimed)
    seq, robot = started(plan=plan)
    run(seq, robot, until=_until_phase(Phase.POSITION_ARM))
    ok, _ = seq.request_abort('abort requested', robot.observe())
    assert ok
    _, result = run(seq, robot)
    assert robot.halted == 1 and result.aborted_in == 'position_arm'
    assert result.reason == 'abort requested'
    assert not any(c == ('gripper', False) for c in robot.calls)  # never attached: no release


def test_position_arm_timeout():
    robot = FakeRobot(joint_rate_radps=0.01)
    seq, _ = started(robot=robot, position_arm_timeout_s=1.0)
    _, result = run(seq, robot)
    assert 'position_arm timed out' in result.reason and 'base_yaw_joint' in result.reason
    assert 'refused' not in result.reason
    assert robot.halted == 1


def test_position_arm_timeout_names_the_arm_drivers_refusal():
    """The arm command goes out on a topic: a refusal is heard only in the driver's status,
    and the timeout names it (a wedged arm once cost a 15 s wait with no cause given)."""
    robot = FakeRobot(joint_rate_radps=0.0)
    robot.health = InputHealth(arm_refusals=1, arm_last_refusal='an older one')
    seq, _ = started(robot=robot, position_arm_timeout_s=1.0)

    def refuse_once_sent(r, out):
        if r.arm_cmd_log:
            r.health = InputHealth(arm_refusals=4, arm_last_refusal='base_yaw_joint: module 13 '
                                   'rejected the move: module 13 is not ready for motion')
    _, result = run(seq, robot, each_tick=refuse_once_sent)
    assert 'position_arm timed out' in result.reason
    assert 'arm_driver refused 3 command(s) since, the last: base_yaw_joint: module 13' \
        in result.reason


def test_grasp_failure_aborts_and_reports():
    robot = FakeRobot(gripper_fails=True)
    seq, _ = started(robot=robot)
    _, result = run(seq, robot)
    assert result.aborted_in == 'grasp' and 'grasp failed' in result.reason
    assert any('gripper not released' in u for u in result.unresolved)


def test_reengage_retries_after_refusals():
    robot = FakeRobot(reengage_refusals=2)
    seq, _ = started(robot=robot)
    _, result = run(seq, robot)
    assert result.outcome == 'success'
    assert [c for c in robot.calls if c == ('clutch', True)] == [('clutch', True)] * 3
    assert robot.clutch_engaged


def test_reengage_that_never_succeeds_is_reported():
    robot = FakeRobot(reengage_refusals=10_000)
    seq, _ = started(robot=robot, reengage_timeout_s=1.0, abort_cleanup_timeout_s=1.0)
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and 'reengage timed out' in result.reason
    assert any('clutches not re-engaged' in u and 'lock angle' in u for u in result.unresolved)
    assert robot.cmd == (0.0, 0.0)


def test_services_that_never_answer_time_out():
    robot = FakeRobot()
    seq, _ = started(robot=robot, grasp_timeout_s=0.5, abort_cleanup_timeout_s=0.5)
    run(seq, robot, until=_until_phase(Phase.GRASP))
    robot.answer_services = False
    _, result = run(seq, robot)
    assert 'grasp timed out' in result.reason
    assert result.unresolved


def test_start_refused_while_running_under_e_stop_or_teleop():
    seq, robot = started()
    ok, msg = seq.start(make_plan(), robot.observe())
    assert not ok and 'running' in msg
    seq2 = Sequencer()
    seq2.setup(FakeRobot())
    assert not seq2.start(make_plan(), Observation(0.0, e_stop=True))[0]
    assert not seq2.start(make_plan(), Observation(0.0, active_source='teleop'))[0]


def test_start_refused_until_odometry_and_engaged_clutches_are_seen():
    robot = FakeRobot()
    robot.clutch_engaged = False
    seq = Sequencer()
    seq.setup(robot)
    ok, msg = seq.start(make_plan(), robot.observe())
    assert not ok and 'clutches not reported engaged' in msg and seq.phase is Phase.IDLE
    robot.clutch_engaged, robot.odom_alive = True, False
    ok, msg = seq.start(make_plan(), robot.observe())
    assert not ok and 'odom' in msg
    assert robot.cmd_log == [] and robot.calls == []


def test_drive_away_needs_confirmed_disengagement():
    robot = FakeRobot(pin_delay_ticks=10_000)     # pins never report retracted
    seq, _ = started(robot=robot, disengage_timeout_s=0.5)
    _, result = run(seq, robot)
    assert 'disengage timed out' in result.reason and 'pin sensors' in result.reason
    assert not robot.nonzero_commands_after(0.0) or all(
        t < result.trial_s for t, _, _ in robot.nonzero_commands_after(0.0))
    assert seq.last_result.drive_away_s is None


def test_trial_can_run_again_after_an_abort():
    seq, robot = started()
    run(seq, robot, max_s=0.2)
    seq.request_abort('abort requested', robot.observe())
    run(seq, robot)
    ok, msg = seq.start(make_plan(grasp=Pose2D(robot.pose.x_m, robot.pose.y_m, 0.0)),
                        robot.observe())
    assert ok, msg
    _, result = run(seq, robot)
    assert result.outcome == 'success'


def _course_plan(heading_rad: float, end_m: float = 1.0, **kwargs) -> TrialPlan:
    """A fake course model: always wants `heading_rad` (relative to the drive's start), and the
    arm's workspace ends `end_m` of path from the grasp."""
    def course(motion: Pose2D, path_m: float) -> CourseStep:
        return CourseStep(8.0 * (heading_rad - motion.yaw_rad), end_m - path_m, 'fake limit')
    return dataclasses.replace(make_plan(**kwargs), course=course)


def test_course_correction_turns_to_the_re_planned_heading_within_the_turn_limits():
    plan = _course_plan(math.radians(20), target=1.0)
    seq, robot = started(plan=plan, course_correction=True)
    turns = []
    _, result = run(seq, robot, each_tick=lambda r, out: turns.append(r.cmd[1])
                    if out.phase == Phase.DRIVE_AWAY else None)
    assert result.outcome == 'success', result
    assert result.key_values()['drive_strategy'] == 'course_correction'
    assert max(turns) > 0.0, 'turns toward the wanted heading (CCW)'
    cfg = SequencerConfig()
    assert max(abs(w) for w in turns) <= cfg.course_max_turn_rate_radps + 1e-9
    turned = robot.pose.yaw_rad - plan.grasp_pose.yaw_rad     # the drive starts at the grasp
    assert turned == pytest.approx(math.radians(20), abs=math.radians(3))


def test_course_correction_brakes_before_the_re_planned_limit():
    # Opening 2 rad/m of x: target 3 rad is out of reach before the 0.8 m workspace end.
    seq, robot = started(plan=_course_plan(0.0, end_m=0.8, target=3.0), course_correction=True)
    _, result = run(seq, robot)
    assert result.outcome == 'failure' and 'fake limit' in result.reason, result
    assert 'corrected drive' in result.reason, result


def test_course_correction_needs_a_plan_with_a_course_model():
    robot = FakeRobot()
    seq = Sequencer(SequencerConfig(course_correction=True))
    seq.setup(robot)
    ok, msg = seq.start(make_plan(), robot.observe())
    assert not ok and 'course model' in msg, msg


# -- grasp-contact sensor (/arm/gripper/attached) --------------------------------------------------

def test_with_a_grasp_sensor_the_happy_path_still_succeeds_without_a_blind_spot_note():
    seq, robot = started(robot=FakeRobot(grasp_sensor=True))
    _, result = run(seq, robot)
    assert result.outcome == 'success', result
    assert not any('no grasp sensor' in n for n in result.notes)


def test_without_a_grasp_sensor_reaching_the_target_is_unconfirmed_never_success():
    """The estimate assumes the grasp held; with no contact sensor a breakaway is invisible."""
    seq, robot = started(robot=FakeRobot(grasp_sensor=False))
    _, result = run(seq, robot)
    assert result.outcome == 'unconfirmed', result
    assert not result.success
    assert 'no grasp sensor confirmed' in result.reason
    assert any('no grasp sensor' in n for n in result.notes), result.notes


def test_without_a_grasp_sensor_a_silent_breakaway_is_not_reported_as_success():
    seq, robot = started(robot=FakeRobot(grasp_sensor=False, grasp_lost=True))
    _, result = run(seq, robot)
    assert result.outcome != 'success', result


def test_grasp_lost_during_drive_away_aborts_at_once_and_stops_the_base():
    seq, robot = started(robot=FakeRobot(grasp_sensor=True))
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    run(seq, robot, max_s=0.3)
    assert seq.phase is Phase.DRIVE_AWAY and robot.cmd[0] > 0.1
    robot.grasp_lost = True           # the plate slips off; odometry, pins, joints look fine
    t_lost = robot.now_s
    out = seq.tick(robot.observe())
    assert out.phase is Phase.ABORTED and robot.cmd == (0.0, 0.0)
    _, result = run(seq, robot)
    _assert_safe_end(robot, result, 'grasp lost (breakaway)')
    assert not result.success and result.time_to_success_s is None
    assert result.aborted_in == 'drive_away'
    assert robot.nonzero_commands_after(t_lost - 1e-9) == []
    assert robot.clutch_engaged and not robot.magnet and result.unresolved == ()


def test_grasp_lost_while_braking_after_the_target_is_never_success():
    seq, robot = started(robot=FakeRobot(grasp_sensor=True))
    run(seq, robot, until=lambda o: _passed_target(seq))
    robot.grasp_lost = True
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and 'grasp lost (breakaway)' in result.reason
    assert any('no success is claimed' in n for n in result.notes)


def test_grasp_lost_while_disengaging_aborts_before_driving():
    seq, robot = started(robot=FakeRobot(grasp_sensor=True))
    run(seq, robot, until=_until_phase(Phase.DISENGAGE))
    robot.grasp_lost = True
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and result.aborted_in == 'disengage'
    assert 'grasp lost (breakaway)' in result.reason and result.drive_away_s is None
    assert robot.clutch_engaged and not robot.magnet


def test_grasp_the_sensor_never_confirms_times_out_in_grasp():
    # The driver said yes (say, an old one without confirmation) but the sensor never agrees.
    robot = FakeRobot(grasp_sensor=True, grasp_lost=True)
    seq, _ = started(robot=robot, grasp_timeout_s=1.0)
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and result.aborted_in == 'grasp'
    assert 'grasp sensor to confirm contact' in result.reason, result.reason
    assert robot.clutch_engaged and not robot.magnet


def test_stall_is_still_caught_from_progress_with_a_sensor():
    seq, robot = started(robot=FakeRobot(grasp_sensor=True))
    run(seq, robot, until=_until_phase(Phase.DRIVE_AWAY))
    real_step = robot.step

    def stuck_step(dt):
        pose = robot.pose
        real_step(dt)
        robot.pose = pose
    robot.step = stuck_step
    _, result = run(seq, robot)
    assert 'progress mismatch' in result.reason and result.outcome == 'aborted'


def test_a_smooth_approach_brings_the_arm_out_while_the_base_drives_and_does_not_move_it_again():
    """With a plan that can check the approach's clearance, the arm is sent to its grasp angles
    as the approach begins; position_arm finds it there and sends nothing more."""
    plan = dataclasses.replace(make_plan(), approach_clear=lambda pose: True)
    seq, robot = started(plan=plan)
    assert isinstance(seq.trial.approach, SmoothApproach)
    assert seq.phase is Phase.APPROACH and robot.arm_cmd_log == [TARGETS]
    run(seq, robot, until=_until_phase(Phase.POSITION_ARM))
    assert robot.pose.distance_to(plan.grasp_pose) <= seq.config.approach.position_tolerance_m
    _, result = run(seq, robot)
    assert result.outcome == 'success', result
    assert robot.arm_cmd_log == [TARGETS]


def test_an_arm_move_the_driver_did_not_follow_is_sent_again():
    class Deaf(FakeRobot):
        ignored = 1                 # moves dropped, as a driver refusing a command would

        def move_arm(self, positions_rad, duration_s):
            if self.ignored:
                self.ignored -= 1
                self.arm_cmd_log.append(dict(positions_rad))
                return
            super().move_arm(positions_rad, duration_s)
    robot = Deaf()
    plan = dataclasses.replace(make_plan(), approach_clear=lambda pose: True)
    seq, _ = started(robot=robot, plan=plan)
    _, result = run(seq, robot)
    assert result.outcome == 'success', result
    assert robot.arm_cmd_log == [TARGETS, TARGETS]
    assert any('sent again' in n for n in result.notes), result.notes


def test_a_base_already_at_the_grasp_pose_does_not_drive_out_and_back_in():
    plan = dataclasses.replace(make_plan(), approach_clear=lambda pose: True)
    robot = FakeRobot(pose=plan.grasp_pose)
    seq, robot = started(robot, plan)
    run(seq, robot, until=lambda out: out.phase is Phase.POSITION_ARM)
    assert all(abs(v) < 1e-9 for _, v, _ in robot.cmd_log), 'the base drove'
    assert robot.pose.distance_to(plan.grasp_pose) < 1e-6


# -- the back-off after the release --------------------------------------------------------------
def _release_time(robot):
    return next(t for t, on, _, _ in robot.gripper_log if not on)


def _record_reengage(seq):
    """each_tick callback: (t, phase, commanded speed, pins in, magnet on) per tick."""
    log = []

    def each_tick(robot, out):
        log.append((robot.now_s, out.phase, robot.cmd[0], robot.clutch_engaged, robot.magnet))
    return log, each_tick


def test_the_base_backs_off_after_the_release_while_the_pins_re_engage():
    seq, robot = started(robot=FakeRobot(pin_delay_ticks=20), backoff_m=0.15,
                         backoff_speed_mps=0.2)
    log, each_tick = _record_reengage(seq)
    run(seq, robot, until=_until_phase(Phase.REENGAGE))
    released_at = robot.pose
    t_release = _release_time(robot)
    # the grasp rule: the magnet went off on a base at rest
    assert next((v, w) for t, on, v, w in robot.gripper_log if not on) == (0.0, 0.0)
    _, result = run(seq, robot, each_tick=each_tick)
    assert result.outcome == 'success', result
    moving = [(t, phase, v, pins, magnet) for t, phase, v, pins, magnet in log if v > 0.0]
    assert moving, 'the base never backed off'
    # every back-off command came in reengage, with the magnet off, forward and gentle
    assert all(phase is Phase.REENGAGE and not magnet for _, phase, _, _, magnet in moving)
    assert max(v for _, _, v, _, _ in moving) <= 0.2 + 1e-9
    assert all(v >= 0.0 for t, v, _ in robot.nonzero_commands_after(t_release))
    # the pins were out when it began and dropped in while the base was still moving
    assert not moving[0][3] and any(pins for *_, pins, _ in moving)
    backed = robot.pose.distance_to(released_at)
    assert 0.15 - BACKOFF_TOLERANCE_M - 0.005 <= backed <= 0.15 + 0.005, backed
    # straight on along the heading the drive left
    assert abs(robot.pose.relative_to(released_at).y_m) < 1e-6
    assert robot.cmd == (0.0, 0.0) and robot.clutch_engaged and seq.phase is Phase.DONE
    assert seq.trial.backoff.done and abs(seq.trial.backoff.driven_m - backed) < 0.01


def test_the_trial_ends_only_once_the_back_off_is_at_rest():
    seq, robot = started(backoff_m=0.3, backoff_speed_mps=0.1)
    log, each_tick = _record_reengage(seq)
    _, result = run(seq, robot, each_tick=each_tick)
    assert result.outcome == 'success'
    pins_in = next(t for t, phase, _, pins, _ in log if phase is Phase.REENGAGE and pins)
    last_motion = max(t for t, _, v, *_ in log if v > 0.0)
    assert pins_in < last_motion < robot.now_s    # the result came on the last tick


def test_no_back_off_when_it_is_zero():
    seq, robot = started(backoff_m=0.0)
    run(seq, robot, until=_until_phase(Phase.REENGAGE))
    t_release = _release_time(robot)
    _, result = run(seq, robot)
    assert result.outcome == 'success'
    assert robot.nonzero_commands_after(t_release) == []


@pytest.mark.parametrize('room_m', [0.05, 0.0])
def test_the_plan_shortens_the_back_off_to_its_clear_room(room_m):
    asked = []

    def backoff_room(motion, opening, wanted_m):
        asked.append((motion, opening, wanted_m))
        return room_m
    plan = dataclasses.replace(make_plan(), backoff_room=backoff_room)
    seq, robot = started(plan=plan, backoff_m=0.2)
    run(seq, robot, until=_until_phase(Phase.REENGAGE))
    released_at, origin = robot.pose, seq.trial.drive.origin
    _, result = run(seq, robot)
    assert result.outcome == 'success'
    (motion, opening, wanted), = asked
    # asked with the motion since the grasp and the opening the drive ended at
    assert abs(motion.x_m - released_at.relative_to(origin).x_m) < 1e-9
    assert opening == pytest.approx(result.max_opening, abs=0.05) and wanted == 0.2
    assert robot.pose.distance_to(released_at) <= room_m + 0.005
    assert any(n.startswith(f'back-off shortened to {room_m:.3f} m of 0.200 m')
               for n in result.notes), result.notes


def test_without_a_grasp_sensor_it_backs_off_after_the_settle_time():
    seq, robot = started(robot=FakeRobot(grasp_sensor=False), backoff_m=0.1)
    run(seq, robot, until=_until_phase(Phase.REENGAGE))
    t_reengage = robot.now_s
    t_release = _release_time(robot)
    assert t_reengage - t_release >= seq.config.release_settle_s - 0.03
    released_at = robot.pose
    _, result = run(seq, robot)
    assert result.outcome == 'unconfirmed'
    assert robot.pose.distance_to(released_at) == pytest.approx(0.1, abs=0.012)


@pytest.mark.parametrize('taker', ['teleop', 'e_stop'])
def test_teleop_or_e_stop_during_the_back_off_stops_it_at_once_and_aborts(taker):
    seq, robot = started(robot=FakeRobot(pin_delay_ticks=40), backoff_m=0.3)
    run(seq, robot, until=_until_phase(Phase.REENGAGE))
    run(seq, robot, max_s=0.4)
    assert seq.phase is Phase.REENGAGE and robot.cmd[0] > 0.05
    if taker == 'e_stop':
        robot.e_stop = True
    else:
        robot.active_source = 'teleop'
    t_switch = robot.now_s
    out = seq.tick(robot.observe())
    assert out.phase is Phase.ABORTED and robot.cmd == (0.0, 0.0)
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and result.aborted_in == 'reengage'
    assert robot.nonzero_commands_after(t_switch - 1e-9) == []


def test_teleop_after_the_back_off_does_not_abort_the_reengage():
    """Once the base stands again the phase no longer holds it (as before the back-off)."""
    seq, robot = started(robot=FakeRobot(reengage_refusals=4), backoff_m=0.05)
    run(seq, robot, until=lambda out: seq.trial.backoff is not None and seq.trial.backoff.done)
    assert seq.phase is Phase.REENGAGE
    robot.active_source = 'teleop'
    _, result = run(seq, robot)
    assert result.outcome == 'success', result


def test_odometry_lost_during_the_back_off_aborts():
    seq, robot = started(robot=FakeRobot(pin_delay_ticks=100), backoff_m=0.3)
    run(seq, robot, until=_until_phase(Phase.REENGAGE))
    run(seq, robot, max_s=0.3)
    assert seq.trial.backing_off
    robot.odom_alive = False
    _, result = run(seq, robot)
    assert result.outcome == 'aborted' and 'odometry lost' in result.reason
    assert robot.cmd == (0.0, 0.0)


@pytest.mark.parametrize('field,value', [('backoff_m', -0.01), ('backoff_m', 0.6),
                                         ('backoff_m', float('nan')),
                                         ('backoff_speed_mps', 0.0),
                                         ('backoff_speed_mps', 1.5)])
def test_config_rejects_a_back_off_out_of_range(field, value):
    with pytest.raises(ValueError, match=field):
        SequencerConfig(**{field: value})
