"""ArmController with a fake bus, fake I/O board and a manual clock (no threads, no ROS).

The fakes stand in for PowerCubeBus and FirmataLink at their Python interface; the real ones
are exercised against the emulators in tests/test_arm_driver_pty.py.
"""

import math

import pytest

from clutch_arm_driver.arm_controller import (
    ArmController,
    ClutchState,
    CommandRefused,
    ControllerConfig,
    JointConfig,
)
from clutch_arm_driver.powercube_bus import ModuleInfo, ModuleLinkStats, PosState
from clutch_arm_driver.powercube_codec import ModuleState, PowerCubeTimeout, StateFlag

JOINTS = (JointConfig('base_yaw_joint', 13, -2.0, 2.0, 1.0, 2.0, 8, 2),
          JointConfig('wrist_yaw_joint', 12, -2.0, 2.0, 1.0, 2.0, 9, 3),
          JointConfig('wrist_pitch_joint', 11, -1.0, 1.0, 1.0, 2.0))


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t

    def sleep(self, s):
        self.t += max(s, 1e-3)


class FakeBus:
    def __init__(self):
        self.module_stats = {m: ModuleLinkStats() for m in (11, 12, 13)}
        self.pos = {11: 0.0, 12: 0.0, 13: 0.0}
        self.words = {m: StateFlag.RAMP_END for m in self.pos}
        self.silent = set()
        self.log = []
        self.versions = {}
        self.config_words = {}

    def _check(self, m):
        if m in self.silent:
            raise PowerCubeTimeout(f'module {m}: no reply')

    def discover(self, ids, window_s=0.0):
        return {m: 0x3518 for m in ids if m not in self.silent}

    def read_identity(self, m):
        self._check(m)
        return self.versions.get(m, 0x3518), self.config_words.get(m, 0)

    def set_two_read_poll(self, m, two_reads):
        self.log.append(('two_read_poll', m, two_reads))

    def enable_watchdog(self, m):
        self.log.append(('enable_watchdog', m))
        self.config_words[m] = self.config_words.get(m, 0) | 0x1000000
        return self.config_words[m]

    def start_move(self):
        self.log.append(('start_move',))

    def read_info(self, m):
        self._check(m)
        return ModuleInfo(m, 0x3518, 1, 160.0, 4096, -3.0, 3.0, 0.5, 1.0, 5.0,
                          ModuleState(self.words[m]))

    def poll(self, ids):
        out = {}
        for m in ids:
            out[m] = PowerCubeTimeout('silent') if m in self.silent else PosState(
                m, self.pos[m], 0x20 | (1 if self.words[m] & (1 | 4) else 0), 0)
        return out

    def read_states(self, ids):
        return {m: ModuleState(self.words[m]) for m in ids}

    def state(self, m):
        self._check(m)
        return ModuleState(self.words[m])

    def home(self, m):
        self._check(m)
        self.log.append(('home', m))
        self.words[m] |= StateFlag.HOME_OK
        self.pos[m] = 0.0

    def halt(self, m):
        self._check(m)
        self.log.append(('halt', m))
        self.words[m] |= StateFlag.HALTED

    def reset(self, m):
        self._check(m)
        self.log.append(('reset', m))
        self.words[m] &= ~(StateFlag.HALTED | StateFlag.ERROR)

    def broadcast(self, command, payload=b''):
        self.log.append(('broadcast', int(command)))

    def ramp_move(self, m, target, vel, acc):
        self._check(m)
        self.log.append(('ramp', m, target, vel, acc))
        self.pos[m] = target

    def get(self, m, param):
        self._check(m)
        return self.pos[m]

    def send_watchdog(self):
        self.log.append(('watchdog',))


class FakeBoard:
    """Solenoid HIGH retracts the pin; it locks again only if the joint is not held away."""

    def __init__(self):
        self.connected = True
        self.out = {}
        self.held_away = set()
        self.stuck = set()
        self.locked = {2: True, 3: True}

    def digital_write(self, pin, value):
        self.out[pin] = value
        sensor = {8: 2, 9: 3}.get(pin)
        if sensor is not None and sensor not in self.stuck:
            if value:
                self.locked[sensor] = False
            elif sensor not in self.held_away:
                self.locked[sensor] = True
        return True

    def digital_read(self, pin):
        return self.locked.get(pin)


@pytest.fixture
def rig():
    bus, board, clock = FakeBus(), FakeBoard(), Clock()
    ctl = ArmController(bus, board, ControllerConfig(JOINTS, magnet_pin=10),
                        clock=clock, sleep=clock.sleep)
    ctl.start_up()
    ctl.activate()
    ctl.poll_once()
    return ctl, bus, board, clock


def test_start_up_homes_and_allows_motion(rig):
    ctl, bus, board, _ = rig
    assert {('home', m) for m in (11, 12, 13)} <= set(bus.log)
    assert ctl.clutch_engaged()
    ctl.move({'base_yaw_joint': 0.3, 'wrist_pitch_joint': -0.2}, duration_s=2.0)
    ramps = [e for e in bus.log if e[0] == 'ramp']
    assert [(e[1], e[2]) for e in ramps] == [(13, 0.3), (11, -0.2)]
    # velocity limited by the module's own MaxVel (0.5) and slowed for a 2 s move
    assert all(e[3] <= 0.5 for e in ramps)
    assert board.out[8] is False and board.out[10] is False


@pytest.mark.parametrize('targets,reason', [
    ({'base_yaw_joint': 2.5}, 'outside'),
    ({'base_yaw_joint': math.nan}, 'finite'),
    ({'elbow': 0.1}, 'unknown joint'),
    ({}, 'no joints'),
])
def test_bad_commands_are_refused_with_a_reason(rig, targets, reason):
    ctl, bus, _, _ = rig
    with pytest.raises(CommandRefused, match=reason):
        ctl.move(targets)
    assert not [e for e in bus.log if e[0] == 'ramp']
    assert ctl.stats.commands_refused == 1


def test_interlock_disengage_refuse_nan_and_reengage(rig):
    ctl, bus, board, _ = rig
    ok, msg = ctl.set_engaged(False)
    assert ok, msg
    assert set(ctl.clutch.values()) == {ClutchState.COMPLIANT}
    assert not ctl.clutch_engaged()
    sample = dict(zip(ctl.sample().names, ctl.sample().positions_rad))
    assert math.isnan(sample['base_yaw_joint']) and math.isnan(sample['wrist_yaw_joint'])
    assert sample['wrist_pitch_joint'] == 0.0
    with pytest.raises(CommandRefused, match='wrist_yaw_joint: clutch is compliant'):
        ctl.move({'wrist_yaw_joint': 0.1})
    ctl.move({'wrist_pitch_joint': 0.1})  # no clutch on the pitch axis

    board.held_away.add(3)
    ok, msg = ctl.set_engaged(True)
    assert not ok and 'wrist_yaw_joint' in msg and 'did not lock' in msg
    assert ctl.clutch['base_yaw_joint'] is ClutchState.ENGAGED
    assert ctl.clutch['wrist_yaw_joint'] is ClutchState.COMPLIANT
    assert board.out[9] is True  # pin held out again: a defined state
    board.held_away.clear()
    ok, msg = ctl.set_engaged(True)
    assert ok, msg
    assert ctl.clutch_engaged()
    ctl.move({'wrist_yaw_joint': 0.1})


def test_stuck_pin_on_disengage_leaves_the_joint_engaged(rig):
    ctl, _, board, _ = rig
    board.stuck.add(2)
    ok, msg = ctl.set_engaged(False)
    assert not ok and 'base_yaw_joint' in msg and 'did not retract' in msg
    assert ctl.clutch['base_yaw_joint'] is ClutchState.ENGAGED
    assert board.out[8] is False


def test_encoder_on_the_joint_side_reports_positions_and_checks_the_lock_angle():
    bus, board, clock = FakeBus(), FakeBoard(), Clock()
    cfg = ControllerConfig(JOINTS, magnet_pin=10, encoder_sees_joint_when_free=True)
    ctl = ArmController(bus, board, cfg, clock=clock, sleep=clock.sleep)
    ctl.start_up()
    ctl.activate()
    ctl.poll_once()
    assert ctl.set_engaged(False)[0]
    bus.pos[12] = 0.4  # the door pulled the free joint; this encoder sees it
    ctl.poll_once()
    assert dict(zip(ctl.sample().names, ctl.sample().positions_rad))['wrist_yaw_joint'] == 0.4
    ok, msg = ctl.set_engaged(True)
    assert not ok and 'from the lock angle' in msg


def test_silent_module_faults_halts_the_others_and_recovers(rig):
    ctl, bus, _, _ = rig
    bus.silent.add(12)
    for _ in range(ctl.config.silent_after_failures):
        ctl.poll_once()
    assert 'not responding' in ctl.fault_reason()
    assert ('halt', 13) in bus.log and ('halt', 11) in bus.log
    level, message, _ = ctl.module_report('wrist_yaw_joint')
    assert level == 'error' and 'not responding' in message
    with pytest.raises(CommandRefused, match='fault latched'):
        ctl.move({'wrist_pitch_joint': 0.1})
    assert not ctl.recover()[0]
    bus.silent.clear()
    ok, msg = ctl.recover()
    assert ok, msg
    ctl.move({'wrist_pitch_joint': 0.1})


def test_whole_bus_silence_waits_for_the_bus_timeout(rig):
    ctl, bus, _, clock = rig
    bus.silent = {11, 12, 13}
    for _ in range(5):
        ctl.poll_once()
        clock.t += 0.01
    assert not ctl.fault_reason()  # might be this host starving; not yet a verdict
    clock.t += ctl.config.bus_silent_timeout_s
    ctl.poll_once()
    assert ctl.fault_reason().count('not responding') == 3


def test_module_error_bit_faults_and_halts(rig):
    ctl, bus, _, _ = rig
    bus.words[11] |= StateFlag.ERROR
    ctl.poll_once()  # short state says not ready -> the state word is read
    assert 'wrist_pitch_joint' in ctl.fault_reason() and 'ERROR' in ctl.fault_reason()
    assert ('halt', 13) in bus.log


def test_e_stop_halts_all_latches_and_release_resets(rig):
    ctl, bus, _, _ = rig
    ctl.set_e_stop(True)
    assert {('halt', m) for m in (11, 12, 13)} <= set(bus.log)
    with pytest.raises(CommandRefused, match='e-stop'):
        ctl.move({'wrist_pitch_joint': 0.1})
    assert not ctl.home()[0] and not ctl.recover()[0]
    ctl.set_e_stop(False)
    assert ('reset', 11) in bus.log
    ctl.move({'wrist_pitch_joint': 0.1})


@pytest.mark.parametrize('magnet_on,pins_out', [(True, True), (True, False), (False, True)])
def test_e_stop_holds_the_magnet_and_the_pins_as_it_found_them(rig, magnet_on, pins_out):
    ctl, _, board, _ = rig
    ctl.set_magnet(magnet_on)
    if pins_out:
        assert ctl.set_engaged(False)[0]
    before = (dict(board.out), dict(board.locked), dict(ctl.clutch), ctl.magnet_on)
    ctl.set_e_stop(True)
    for request in (lambda: ctl.set_magnet(False), lambda: ctl.set_magnet(True),
                    lambda: ctl.set_engaged(False), lambda: ctl.set_engaged(True)):
        ok, msg = request()
        assert not ok and 'e-stop is latched' in msg
    assert (dict(board.out), dict(board.locked), dict(ctl.clutch), ctl.magnet_on) == before
    assert ctl.stats.e_stop_refusals == 4
    assert ctl.stats.as_dict()['e_stop_refusals'] == '4'
    ctl.set_e_stop(False)
    assert ctl.set_magnet(False)[0] and board.out[10] is False


def test_recover_is_refused_while_the_e_stop_is_latched(rig):
    ctl, bus, _, _ = rig
    assert ctl.set_engaged(False)[0]
    ctl.set_e_stop(True)
    bus.log.clear()
    ok, msg = ctl.recover()
    assert not ok and 'e-stop is latched' in msg and 'release /e_stop' in msg
    assert not [e for e in bus.log if e[0] == 'reset']
    assert not ctl.clutch_engaged()


def test_recover_after_the_e_stop_reengages_the_pins_in_one_call(rig):
    ctl, bus, board, _ = rig
    assert ctl.set_engaged(False)[0]
    ctl.set_e_stop(True)
    ctl.set_e_stop(False)
    bus.log.clear()
    ok, msg = ctl.recover()
    assert ok, msg
    assert {('reset', m) for m in (11, 12, 13)} <= set(bus.log)
    assert ctl.clutch_engaged() and board.out[8] is False and board.out[9] is False
    assert 'engaged: base_yaw_joint, wrist_yaw_joint' in msg and 'magnet' not in msg
    ctl.move({'base_yaw_joint': 0.2})


def test_recover_leaves_the_magnet_on_and_says_so(rig):
    ctl, _, board, _ = rig
    ctl.set_magnet(True)
    assert ctl.set_engaged(False)[0]
    ctl.set_e_stop(True)
    ctl.set_e_stop(False)
    ok, msg = ctl.recover()
    assert ok, msg
    assert board.out[10] is True and ctl.magnet_on
    assert 'magnet still on' in msg and ctl.clutch_engaged()


def test_recover_reports_pins_that_do_not_lock_and_leaves_them_out(rig):
    ctl, _, board, _ = rig
    ctl.set_magnet(True)
    assert ctl.set_engaged(False)[0]
    board.held_away.add(3)   # the grasp holds the joint away from its lock angle
    ok, msg = ctl.recover()
    assert not ok and 'clutches not re-engaged' in msg and 'did not lock' in msg
    assert 'magnet still on' in msg
    assert ctl.clutch['wrist_yaw_joint'] is ClutchState.COMPLIANT and board.out[9] is True
    assert board.out[10] is True


def test_magnet_and_inactive_refusal(rig):
    ctl, _, board, _ = rig
    ok, msg = ctl.set_magnet(True)
    assert ok and board.out[10] is True and 'cannot be confirmed' in msg  # no grasp sensor
    ctl.deactivate()
    with pytest.raises(CommandRefused, match='not active'):
        ctl.move({'wrist_pitch_joint': 0.1})
    board.connected = False
    assert not ctl.set_magnet(False)[0]
    assert not ctl.clutch_engaged()


class SensorBoard(FakeBoard):
    """FakeBoard plus a grasp-contact sensor on D4: HIGH while the magnet holds the plate."""

    def __init__(self, plate_in_reach=True):
        super().__init__()
        self.plate_in_reach = plate_in_reach
        self.locked[4] = False

    def digital_write(self, pin, value):
        if pin == 10:
            self.locked[4] = bool(value) and self.plate_in_reach
        return super().digital_write(pin, value)


def sensor_rig(board, timeout_s=0.5):
    bus, clock = FakeBus(), Clock()
    logs = []
    ctl = ArmController(bus, board, ControllerConfig(JOINTS, magnet_pin=10, grasp_sensor_pin=4,
                                                     grasp_confirm_timeout_s=timeout_s),
                        clock=clock, sleep=clock.sleep, log=logs.append)
    ctl.start_up()
    ctl.activate()
    ctl.poll_once()
    return ctl, clock, logs


def test_attach_succeeds_only_once_the_sensor_confirms_contact():
    board = SensorBoard()
    ctl, clock, _ = sensor_rig(board)
    assert ctl.grasp_attached() is False
    ok, msg = ctl.set_magnet(True)
    assert ok and 'contact confirmed by D4' in msg and ctl.grasp_attached() is True
    assert ctl.grasp_report()[:2] == ('ok', 'attached')


def test_attach_without_contact_fails_after_the_timeout_with_a_reason():
    board = SensorBoard(plate_in_reach=False)
    ctl, clock, _ = sensor_rig(board, timeout_s=0.3)
    t0 = clock.t
    ok, msg = ctl.set_magnet(True)
    assert not ok and 'no contact' in msg and 'D4' in msg
    assert 0.3 <= clock.t - t0 < 0.35
    assert board.out[10] is True and ctl.magnet_on      # left on, and said so
    assert ctl.stats.grasp_unconfirmed == 1
    assert ctl.grasp_report()[:2] == ('warn', 'magnet on, no contact')


def test_contact_lost_while_the_magnet_is_on_counts_as_a_breakaway():
    board = SensorBoard()
    ctl, _, logs = sensor_rig(board)
    assert ctl.set_magnet(True)[0]
    ctl.poll_once()
    board.locked[4] = False                   # the plate slipped off; magnet still on
    ctl.poll_once()
    assert ctl.stats.grasp_losses == 1 and any('breakaway' in m for m in logs)
    assert ctl.grasp_report()[0] == 'warn'
    # Re-grasp, then a commanded release: the contact goes away but that is no breakaway.
    board.locked[4] = True
    ctl.poll_once()
    assert ctl.set_magnet(False) == (True, 'magnet off')
    ctl.poll_once()
    assert ctl.stats.grasp_losses == 1 and ctl.grasp_attached() is False


def test_grasp_unknown_without_a_sensor_and_false_when_the_bridge_is_gone(rig):
    ctl, _, board, _ = rig
    assert ctl.grasp_attached() is None and not ctl.has_grasp_sensor
    assert ctl.grasp_report()[2]['attached'] == 'unknown'
    board2 = SensorBoard()
    ctl2, _, _ = sensor_rig(board2)
    assert ctl2.set_magnet(True)[0]
    board2.connected = False
    assert ctl2.grasp_attached() is False


# -- multi-point trajectories ----------------------------------------------------------------
def _ramps(bus):
    return [e for e in bus.log if e[0] == 'ramp']


def test_trajectory_ramps_through_every_point_at_its_time(rig):
    ctl, bus, _, clock = rig
    ctl.follow([(1.0, {'base_yaw_joint': 0.5}), (2.0, {'base_yaw_joint': 1.0}),
                (4.0, {'base_yaw_joint': 0.2, 'wrist_yaw_joint': -0.3})])
    assert [e[2] for e in _ramps(bus)] == [0.5]          # the first point at once
    assert ctl.trajectory_points_pending == 2
    clock.t += 0.99
    ctl.poll_once()
    assert len(_ramps(bus)) == 1                         # not due yet
    clock.t += 0.02
    ctl.poll_once()
    assert [(e[1], e[2]) for e in _ramps(bus)] == [(13, 0.5), (13, 1.0)]
    clock.t += 2.0
    ctl.poll_once()
    assert [(e[1], e[2]) for e in _ramps(bus)[2:]] == [(13, 0.2), (12, -0.3)]
    assert ctl.trajectory_points_pending == 0
    # the 0.8 rad of the last segment spread over its 2 s: slower than the 1 rad/s limit
    assert _ramps(bus)[2][3] < 1.0


@pytest.mark.parametrize('points, reason', [
    ([(1.0, {'base_yaw_joint': 0.5}), (1.0, {'base_yaw_joint': 0.6})], 'does not increase'),
    ([(1.0, {'base_yaw_joint': 0.5}), (2.0, {'base_yaw_joint': 9.0})], 'outside'),
    ([(1.0, {'base_yaw_joint': 0.5}), (2.0, {'base_yaw_joint': math.nan})], 'finite'),
    ([(math.inf, {'base_yaw_joint': 0.5})], 'time_from_start'),
    ([], 'no points'),
], ids=['times-not-increasing', 'late-point-out-of-range', 'late-point-nan', 'inf-time',
        'empty'])
def test_a_bad_point_anywhere_refuses_the_whole_trajectory(rig, points, reason):
    ctl, bus, _, _ = rig
    with pytest.raises(CommandRefused, match=reason):
        ctl.follow(points)
    assert _ramps(bus) == [] and ctl.trajectory_points_pending == 0


@pytest.mark.parametrize('interrupt', ['e_stop', 'new_command', 'new_trajectory', 'disengage',
                                       'fault'])
def test_the_rest_of_a_trajectory_is_dropped_when_interrupted(rig, interrupt):
    ctl, bus, _, clock = rig
    ctl.follow([(1.0, {'base_yaw_joint': 0.5}), (2.0, {'base_yaw_joint': 1.0}),
                (3.0, {'base_yaw_joint': 1.5})])
    if interrupt == 'e_stop':
        ctl.set_e_stop(True)
    elif interrupt == 'new_command':
        ctl.move({'wrist_yaw_joint': 0.1})
    elif interrupt == 'new_trajectory':
        ctl.follow([(0.5, {'wrist_yaw_joint': 0.1})])
    elif interrupt == 'disengage':
        assert ctl.set_engaged(False)[0]
    else:
        bus.silent.add(13)
        for _ in range(10):
            clock.t += 0.3
            ctl.poll_once()
    assert ctl.trajectory_points_pending == 0
    assert ctl.stats.trajectories_cut == 1
    before = len(_ramps(bus))
    clock.t += 5.0
    ctl.poll_once()
    assert len(_ramps(bus)) == before     # nothing more of the old trajectory is sent
    assert not any(e[2] in (1.0, 1.5) for e in _ramps(bus))


def test_an_unheard_pin_sensor_is_never_taken_for_compliant_and_its_solenoid_stays_off(rig):
    ctl, _, board, _ = rig
    del board.locked[3]           # the bridge has not reported D3 (wrist lock sensor)
    assert ctl.pin_locked('wrist_yaw_joint') is None and not ctl.clutch_engaged()
    ok, msg = ctl.set_engaged(False)
    assert not ok and 'wrist_yaw_joint (D3)' in msg and 'not energising' in msg
    assert not board.out.get(8) and not board.out.get(9)
    assert set(ctl.clutch.values()) == {ClutchState.ENGAGED}
    fresh = ArmController(FakeBus(), board, ControllerConfig(JOINTS, magnet_pin=10))
    with pytest.raises(CommandRefused, match=r'pin sensor of wrist_yaw_joint \(D3\)'):
        fresh.start_up()


def test_the_magnet_is_not_switched_on_before_its_grasp_sensor_is_heard():
    bus, board, clock = FakeBus(), FakeBoard(), Clock()
    ctl = ArmController(bus, board, ControllerConfig(JOINTS, magnet_pin=10, grasp_sensor_pin=4),
                        clock=clock, sleep=clock.sleep)
    ok, msg = ctl.set_magnet(True)        # FakeBoard has never reported D4
    assert not ok and 'grasp sensor (D4)' in msg and not board.out.get(10)


def test_module_checks_choose_the_poll_release_sync_moves_and_enable_the_watchdog():
    bus, board, clock = FakeBus(), FakeBoard(), Clock()
    bus.versions[13] = 0x2410
    bus.config_words[12] = 0x8000000          # SYNC_MOTION
    ctl = ArmController(bus, board, ControllerConfig(JOINTS, magnet_pin=10,
                                                     watchdog_period_s=0.04),
                        clock=clock, sleep=clock.sleep)
    ctl.start_up()
    assert ('two_read_poll', 13, True) in bus.log and ('two_read_poll', 12, False) in bus.log
    assert {('enable_watchdog', m) for m in (11, 12, 13)} <= set(bus.log)
    ctl.activate()
    ctl.poll_once()
    ctl.move({'base_yaw_joint': 0.1})
    assert ('start_move',) not in bus.log
    ctl.move({'wrist_yaw_joint': 0.1})
    assert bus.log[-1] == ('start_move',)
    values = ctl.module_report('wrist_yaw_joint')[2]
    assert values['config_flags'] == 'SYNC_MOTION' and values['module_watchdog'] == 'on'
    assert ctl.module_report('base_yaw_joint')[2]['poll'] == 'position_and_state'
    assert ctl.stats.watchdog_refreshes == 1 and bus.log.count(('watchdog',)) == 1


def test_shutdown_outputs_are_off_without_a_grasp_and_left_alone_with_one(rig):
    ctl, _, board, _ = rig
    assert ctl.set_engaged(False)[0] and board.out[8] and board.out[9]
    assert ctl.set_magnet(True)[0]               # no grasp sensor: a held door cannot be ruled out
    assert ctl.safe_outputs().startswith('grasp held') and board.out[8] and board.out[10]
    assert ctl.set_magnet(False)[0]
    assert ctl.safe_outputs().startswith('safe state:')
    assert not board.out[8] and not board.out[9] and not board.out[10]
    board.connected = False
    assert 'outputs left as the board has them' in ctl.safe_outputs()
