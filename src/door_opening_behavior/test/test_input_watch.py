"""The input watch (ROS-free): last-seen times and statuses -> the cause a trial names."""

import pytest

from door_opening_behavior.input_watch import (
    ATTACHED,
    BASE_STATUS,
    CAN_STATUS,
    CONTROLLER_STATUS,
    ERROR,
    JOINT_STATES,
    RECORDER_STATUS,
    InputWatch,
    WatchConfig,
)

OK, WARN = 0, 1


def fed(t_s: float, watch: InputWatch | None = None) -> InputWatch:
    """A watch that heard every input, healthy, at t_s."""
    watch = watch or InputWatch(WatchConfig())
    for topic in (JOINT_STATES, ATTACHED):
        watch.heard(topic, t_s)
    for name in (BASE_STATUS, CAN_STATUS, CONTROLLER_STATUS, RECORDER_STATUS,
                 'arm_driver: wrist_yaw_joint module'):
        watch.status(name, OK, 'ok', {'module_id': '13'}, t_s)
    return watch


def ticking(watch: InputWatch, t0: float, t1: float, dt: float = 0.02):
    """health() at every tick from t0 to t1 (the node calls it each tick); the last one."""
    t, health = t0, None
    while t <= t1 + 1e-9:
        health = watch.health(t)
        t += dt
    return health


def test_inputs_never_heard_are_no_fault():
    health = InputWatch().health(100.0)
    assert health.trial_fault is None and health.recorder is None and health.held_by is None


def test_a_healthy_stack_is_healthy():
    assert fed(0.0).health(0.1).trial_fault is None


def test_joint_states_that_stop_mean_the_arm_driver_is_gone():
    watch = fed(0.0)
    for t in (0.1, 0.2, 0.3):
        watch.heard(ATTACHED, t)
    health = ticking(watch, 0.0, 0.52)
    assert health.arm_driver_gone.startswith('arm driver gone (no /joint_states for 0.5')
    assert health.trial_fault == health.arm_driver_gone


def test_a_stall_of_this_process_gives_every_input_its_timeout_afresh():
    watch = fed(0.0)
    ticking(watch, 0.0, 0.1)
    assert watch.health(2.0).trial_fault is None          # the first call after a 1.9 s gap
    health = ticking(watch, 2.0, 2.52)
    assert health.arm_driver_gone is not None


@pytest.mark.parametrize('message', ['rFLEX port down: [Errno 5] Input/output error',
                                     'no odometry reports from the rFLEX'])
def test_the_bridge_reporting_an_error_is_a_lost_base_link(message):
    watch = fed(0.0)
    watch.status(BASE_STATUS, ERROR, message, {}, 0.05)
    assert watch.health(0.06).base_link == f'lost base link: {BASE_STATUS}: {message}'


def test_a_bridge_that_stops_reporting_is_a_lost_base_link():
    watch = fed(0.0)
    health = ticking(watch, 0.0, 3.1)
    assert health.base_link.startswith('lost base link: base_bridge silent')


def test_a_warning_is_no_fault():
    watch = fed(0.0)
    watch.status(BASE_STATUS, WARN, 'brake on', {}, 0.05)
    watch.status(CONTROLLER_STATUS, WARN, 'e-stop latched', {}, 0.05)
    assert watch.health(0.06).trial_fault is None


def test_arm_faults_name_the_can_bus_before_the_modules_it_silenced():
    watch = fed(0.0)
    watch.status('arm_driver: wrist_yaw_joint module', ERROR, 'not responding',
                 {'module_id': '13'}, 0.05)
    assert (watch.health(0.06).arm_fault
            == 'arm module fault: wrist_yaw_joint module 13: not responding')
    watch.status(CAN_STATUS, ERROR, 'interface lost, reopening', {}, 0.07)
    assert watch.health(0.08).arm_fault.startswith('CAN interface lost')


def test_a_recorder_that_stops_is_reported_but_no_trial_fault():
    watch = fed(0.0)
    for t in (1.0, 2.0, 3.0):
        for name in (BASE_STATUS, CONTROLLER_STATUS):
            watch.status(name, OK, 'ok', {}, t)
        watch.heard(ATTACHED, t)
        watch.heard(JOINT_STATES, t)
    health = ticking(watch, 3.0, 3.1)
    assert health.recorder.startswith('recorder stopped (trial_recorder silent for 3.1')
    assert health.trial_fault is None
    watch.status(RECORDER_STATUS, ERROR, 'write failed', {}, 3.2)
    assert watch.health(3.21).recorder == 'recorder stopped (trial_recorder: write failed)'


def test_the_teleop_hold_lasts_from_teleop_until_its_hold_after_it():
    watch = InputWatch(WatchConfig(teleop_hold_s=2.0))
    watch.source('autonomy', 0.0)
    assert watch.health(0.1).held_by is None
    watch.source('teleop', 1.0)
    assert watch.health(1.5).held_by == 'teleop'
    watch.source('none', 2.0)
    health = watch.health(3.5)
    assert health.held_by == 'teleop' and health.hold_left_s == pytest.approx(0.5)
    assert watch.health(4.01).held_by is None


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match='joint_states_timeout_s'):
        WatchConfig(joint_states_timeout_s=-1.0)


def test_a_status_level_reads_as_rclpy_gives_it_and_as_an_int():
    from types import SimpleNamespace

    from door_opening_behavior.conversions import status_level
    assert status_level(SimpleNamespace(level=b'\x02')) == ERROR
    assert status_level(SimpleNamespace(level=1)) == WARN


def _odom(stamp_s: float):
    from types import SimpleNamespace as NS
    sec = int(stamp_s)
    return NS(header=NS(stamp=NS(sec=sec, nanosec=int((stamp_s - sec) * 1e9))),
              pose=NS(pose=NS(position=NS(x=1.0, y=2.0, z=0.0),
                              orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))),
              twist=NS(twist=NS(linear=NS(x=0.5), angular=NS(z=0.0))))


def test_odometry_is_as_old_as_its_stamp_when_the_stamp_is_this_clocks():
    from door_opening_behavior.conversions import odom_to_sample
    assert odom_to_sample(_odom(99.6), 100.0).received_s == pytest.approx(99.6)
    # no stamp, or another machine's clock: as old as its arrival
    assert odom_to_sample(_odom(0.0), 100.0).received_s == 100.0
    assert odom_to_sample(_odom(100.5), 100.0).received_s == 100.0


def test_a_link_lost_source_is_a_lost_base_link_while_it_lasts():
    watch = fed(0.0)
    watch.source('link_lost', 0.1)
    assert watch.health(0.2).base_link == 'lost base link: base_bridge reports the rFLEX link lost'
    watch.source('autonomy', 0.3)
    assert watch.health(0.4).base_link is None


def test_the_arm_drivers_refusals_are_read_from_its_controller_status():
    watch = fed(0.0)
    assert (watch.health(0.1).arm_refusals, watch.health(0.1).arm_last_refusal) == (0, '')
    watch.status(CONTROLLER_STATUS, OK, 'active', {
        'commands_refused': '2', 'last_refusal': 'base_yaw_joint: module 13 rejected the move'},
        0.2)
    health = watch.health(0.3)
    assert health.arm_refusals == 2 and 'module 13 rejected' in health.arm_last_refusal
    assert health.trial_fault is None                  # a refusal alone ends no trial
    watch.status(CONTROLLER_STATUS, OK, 'active', {'commands_refused': 'many'}, 0.4)
    assert watch.health(0.5).arm_refusals == 0         # unreadable: not made up
