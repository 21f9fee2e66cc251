"""BaseController with a recording transport and a hand-driven clock (no ports, no ROS)."""

import math
import struct

import pytest

from atrv_base_bridge import codec
from atrv_base_bridge.codec import AxisCommand, MotorReport, SysStatus
from atrv_base_bridge.controller import BaseController, ControllerConfig
from atrv_base_bridge.conversions import RflexScale
from atrv_base_bridge.mux import AUTONOMY, TELEOP, MuxConfig


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class RecordingLink:
    """Stands in for RflexLink: keeps what would have gone on the wire, decoded."""

    def __init__(self) -> None:
        self.connected = True
        self.sent: list[codec.Packet] = []
        self.up = True

    def send(self, packet):
        if not self.up:
            return False
        codec.encode_packet(packet)  # must be encodable
        self.sent.append(packet)
        return True

    def host_messages(self):
        return [codec.parse_from_host(p) for p in self.sent]

    def axis_commands(self):
        return [m for m in self.host_messages() if isinstance(m, AxisCommand)]

    def opcodes(self):
        return [(p.port, p.opcode) for p in self.sent]


CFG = ControllerConfig(mux=MuxConfig(cmd_timeout_s=0.25, teleop_hold_s=1.0,
                                     max_accel_mps2=10.0, max_turn_accel_radps2=10.0))


def make(config=CFG):
    clock, link = Clock(), RecordingLink()
    odoms = []
    ctl = BaseController(config, clock, odoms.append)
    ctl.attach(link)
    return ctl, link, clock, odoms


SCALE = RflexScale()


def velocity(cmd: AxisCommand) -> float:
    return (1 if cmd.forward else -1) * cmd.speed_raw / SCALE.units_per_si(cmd.axis)


def test_startup_sequence_follows_the_reference():
    ctl, link, _, _ = make()
    ctl.start_reports()
    assert link.opcodes()[:3] == [(codec.MOT, codec.MOT_SYSTEM_REPORT_REQ),
                                  (codec.DIO, codec.DIO_REPORTS_REQ),
                                  (codec.MOT, codec.MOT_SET_DEFAULTS)]
    assert link.host_messages()[0] == codec.ReportRequest(100000, 3)
    axes = link.axis_commands()
    assert [a.axis for a in axes] == [0, 1] and all(a.speed_raw == 0 for a in axes)
    assert link.opcodes()[-1] == (codec.SYS, codec.SYS_STATUS)


def test_inactive_controller_never_sends_motion():
    ctl, link, clock, _ = make()
    ctl.command(AUTONOMY, 0.3, 0.0)
    clock.t += 0.05
    ctl.tick()
    assert link.sent == []


def test_command_goes_out_at_once_then_every_tick_then_zero_on_timeout():
    ctl, link, clock, _ = make()
    ctl.activate()
    assert (codec.MOT, codec.MOT_BRAKE_RELEASE) in link.opcodes()
    link.sent.clear()
    clock.t += 0.05
    ctl.command(AUTONOMY, 0.3, -0.2)
    first = link.axis_commands()
    assert [a.axis for a in first] == [0, 1]
    assert velocity(first[0]) == pytest.approx(0.3, abs=1e-4)
    assert velocity(first[1]) == pytest.approx(-0.2, abs=1e-4)
    sent_at = {}
    for _ in range(10):  # 0.5 s of ticks, no new command
        clock.t += 0.05
        link.sent.clear()
        out = ctl.tick()
        sent_at[round(clock.t - 100.05, 2)] = (out.source, velocity(link.axis_commands()[0]))
    assert sent_at[0.25][0] == AUTONOMY
    assert sent_at[0.3] == ('none', 0.0)  # timeout 0.25 s: zero by the next resend


def test_e_stop_sends_zero_immediately_and_latches():
    ctl, link, clock, _ = make()
    ctl.activate()
    ctl.command(TELEOP, 0.4, 0.0)
    link.sent.clear()
    ctl.set_e_stop(True)
    assert velocity(link.axis_commands()[0]) == 0.0
    clock.t += 0.05
    ctl.command(TELEOP, 0.4, 0.0)
    ctl.tick()
    assert all(a.speed_raw == 0 for a in link.axis_commands())
    assert ctl.last_output.source == 'e_stop'
    clock.t += CFG.e_stop_brake_timeout_s
    ctl.tick()
    link.sent.clear()
    ctl.set_e_stop(False)
    assert codec.brake(False) in link.sent
    clock.t += 0.05
    ctl.command(TELEOP, 0.4, 0.0)
    assert ctl.last_output.source == TELEOP


def _period(ctl, clock, distance_m, v_mps, dt_s=0.1):
    """One report period of the rFLEX: translation then rotation, `dt_s` after the last."""
    clock.t += dt_s
    ts = int(clock.t * 1000)
    ctl.on_packet(codec.motor_report(MotorReport(0, ts, 0, SCALE.distance_raw(distance_m),
                                                 SCALE.distance_raw(v_mps), 0, 0)))
    ctl.on_packet(codec.motor_report(MotorReport(0, ts, 1, 0, 0, 0, 0)))


def _brakes(link):
    return [p for p in link.sent if p in (codec.brake(True), codec.brake(False))]


def test_e_stop_ramps_at_the_e_stop_deceleration_and_brakes_once_odometry_is_still():
    ctl, link, clock, _ = make()
    ctl.activate()
    ctl.command(AUTONOMY, 0.4, 0.0)
    _period(ctl, clock, 0.0, 0.4)
    link.sent.clear()
    ctl.set_e_stop(True)
    trans = link.axis_commands()[0]
    assert trans.speed_raw == 0
    assert trans.accel_raw == SCALE.distance_raw(CFG.e_stop_decel_mps2)  # the stop's ramp
    assert _brakes(link) == []            # never the brake on a base that may still move
    distance = 0.0
    for v in (0.3, 0.15, 0.05):           # decelerating: no brake yet
        distance += v * 0.1
        _period(ctl, clock, distance, v)
        ctl.tick()
        assert _brakes(link) == [] and ctl.last_output.source == 'e_stop'
    _period(ctl, clock, distance, 0.0)    # still
    ctl.tick()
    assert _brakes(link) == [codec.brake(True)]
    assert ctl.stop_record.brake_reason == 'stopped'
    for _ in range(5):
        clock.t += 0.05
        ctl.tick()
    assert _brakes(link) == [codec.brake(True)], 'set once'
    assert all(a.speed_raw == 0 and a.accel_raw in (SCALE.distance_raw(2.0),
                                                    SCALE.angle_raw(4.0))
               for a in link.axis_commands())


def test_e_stop_brakes_after_the_timeout_when_odometry_never_says_still():
    ctl, link, clock, _ = make()
    ctl.activate()
    t0 = clock.t
    ctl.set_e_stop(True)
    while clock.t - t0 < CFG.e_stop_brake_timeout_s - 0.06:
        _period(ctl, clock, clock.t, 0.5, dt_s=0.05)   # still moving (a base that coasts)
        ctl.tick()
        assert codec.brake(True) not in link.sent
    clock.t = t0 + CFG.e_stop_brake_timeout_s
    ctl.tick()
    assert codec.brake(True) in link.sent
    assert ctl.stop_record.brake_reason == 'timeout'
    assert ctl.status()['last_stop_brake_after_s'] == f'{CFG.e_stop_brake_timeout_s:.3f}'


def test_brake_stays_set_while_e_stop_latched_through_activate_and_reconnect():
    ctl, link, clock, _ = make()
    ctl.activate()
    ctl.set_e_stop(True)
    clock.t += CFG.e_stop_brake_timeout_s
    ctl.tick()
    ctl.deactivate()
    link.sent.clear()
    ctl.activate()
    assert _brakes(link) == [codec.brake(True)]
    ctl.on_connect()
    assert codec.brake(False) not in link.sent
    clock.t += 0.05
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert ctl.tick().source == 'e_stop'
    link.sent.clear()
    ctl.set_e_stop(False)
    assert _brakes(link) == [codec.brake(False)]
    link.sent.clear()
    ctl.on_connect()
    assert _brakes(link) == [codec.brake(False)]


def _bumper(ctl, state):
    ctl.on_packet(codec.dio_report(codec.DioReport(0, 0x40, state, update=True)))


def test_bumper_stops_and_latches_until_e_stop_release_with_bumper_clear():
    ctl, link, clock, _ = make()
    ctl.activate()
    ctl.command(AUTONOMY, 0.3, 0.0)
    _bumper(ctl, 0x0001)
    clock.t += 0.05
    link.sent.clear()
    assert ctl.tick().source == 'bumper'
    assert link.axis_commands()[0].speed_raw == 0
    assert link.axis_commands()[0].accel_raw == SCALE.distance_raw(CFG.e_stop_decel_mps2)
    assert ctl.bumper_latched and ctl.status()['bumpers'] == '0x0001'
    _period(ctl, clock, 0.0, 0.0)
    ctl.tick()
    assert codec.brake(True) in link.sent
    _bumper(ctl, 0)                       # let go: still latched
    clock.t += 0.05
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert ctl.tick().source == 'bumper'
    _bumper(ctl, 0x0002)
    ctl.set_e_stop(False)                 # pressed again: the release does not clear it
    assert ctl.bumper_latched
    _bumper(ctl, 0)
    link.sent.clear()
    ctl.set_e_stop(False)
    assert not ctl.bumper_latched and _brakes(link) == [codec.brake(False)]
    clock.t += 0.05
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert ctl.tick().source == AUTONOMY


def test_unlatched_bumper_holds_only_while_pressed_and_can_be_ignored():
    cfg = ControllerConfig(mux=CFG.mux, bumper_latch=False)
    ctl, link, clock, _ = make(cfg)
    ctl.activate()
    _bumper(ctl, 1)
    clock.t += 0.05
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert ctl.tick().source == 'bumper' and not ctl.bumper_latched
    _bumper(ctl, 0)
    clock.t += 0.05
    assert ctl.tick().source == 'none'    # the command before the let-go is forgotten
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert ctl.tick().source == AUTONOMY
    ctl, link, clock, _ = make(ControllerConfig(mux=CFG.mux, bumper_stop=False))
    ctl.activate()
    _bumper(ctl, 1)
    ctl.command(AUTONOMY, 0.3, 0.0)
    clock.t += 0.05
    assert ctl.tick().source == AUTONOMY and ctl.status()['bumpers'] == '0x0001'


def test_lost_reports_or_port_stop_the_base_as_link_lost_until_reports_return():
    ctl, link, clock, _ = make()
    ctl.activate()
    _period(ctl, clock, 0.0, 0.0)
    ctl.command(AUTONOMY, 0.3, 0.0)
    clock.t += CFG.link_lost_s + 0.01      # no report since
    ctl.command(AUTONOMY, 0.3, 0.0)
    link.sent.clear()
    assert ctl.tick().source == 'link_lost'
    assert link.axis_commands()[0].speed_raw == 0
    assert link.axis_commands()[0].accel_raw == SCALE.distance_raw(CFG.e_stop_decel_mps2)
    assert codec.brake(True) not in link.sent
    _period(ctl, clock, 0.0, 0.0, dt_s=0.0)
    assert ctl.tick().source == 'none'     # back, but nothing from before the loss resumes
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert ctl.tick().source == AUTONOMY
    link.connected = False
    assert ctl.tick().source == 'link_lost'
    assert ctl.status()['link_losses'] == 2


def test_rejected_command_is_counted_and_not_sent():
    ctl, link, clock, _ = make()
    ctl.activate()
    link.sent.clear()
    assert not ctl.command(AUTONOMY, math.nan, 0.0)
    assert link.sent == []
    assert ctl.status()['commands_rejected_non_finite'] == 1


def test_deactivate_and_shutdown_leave_base_stopped_and_braked():
    ctl, link, clock, _ = make()
    ctl.activate()
    ctl.command(AUTONOMY, 0.3, 0.0)
    link.sent.clear()
    ctl.deactivate()
    assert all(a.speed_raw == 0 for a in link.axis_commands())
    assert link.axis_commands()[0].accel_raw == SCALE.distance_raw(CFG.e_stop_decel_mps2)
    assert _brakes(link) == []                    # not on a base that may still move
    clock.t += 0.05
    ctl.command(AUTONOMY, 0.3, 0.0)
    ctl.tick()
    assert link.axis_commands()[2:] == [] and _brakes(link) == []
    _period(ctl, clock, 0.0, 0.0)                 # still
    ctl.tick()
    assert _brakes(link) == [codec.brake(True)]
    ctl.activate()
    link.sent.clear()
    ctl.deactivate()
    clock.t += CFG.e_stop_brake_timeout_s         # no odometry: the timeout
    ctl.tick()
    assert _brakes(link) == [codec.brake(True)]
    link.sent.clear()
    ctl.shutdown()
    ops = link.opcodes()
    assert ops[:2] == [(codec.MOT, codec.MOT_AXIS_SET_DIR)] * 2
    assert ops[2:] == [(codec.MOT, codec.MOT_SET_DEFAULTS),
                       (codec.MOT, codec.MOT_SYSTEM_REPORT_REQ),
                       (codec.DIO, codec.DIO_REPORTS_REQ), (codec.SONAR, codec.SONAR_RUN),
                       (codec.MOT, codec.MOT_BRAKE_SET)]
    assert link.host_messages()[3] == codec.ReportRequest(0, 0)


def test_zero_speed_workaround_and_no_stuffing_options():
    cfg = ControllerConfig(zero_speed_workaround=True, tx_stuffing=False)
    ctl, link, clock, _ = make(cfg)
    ctl.activate()
    assert all(a.speed_raw == 1 for a in link.axis_commands())
    # 0x1b in the low byte of the rotation speed: avoided when stuffing is off
    ctl.command(AUTONOMY, 0.0, 0x1B / 37781.0)
    for packet in link.sent:
        assert not codec.needs_stuffing(packet)


def test_reports_become_odometry_and_status():
    ctl, link, clock, odoms = make()
    scale = SCALE
    for i in range(3):
        ctl.on_packet(codec.motor_report(MotorReport(0, i, 0, scale.distance_raw(0.1 * i),
                                                     scale.distance_raw(0.3), 0, 0)))
        ctl.on_packet(codec.motor_report(MotorReport(0, i, 1, 0, 0, 0, 0)))
    assert len(odoms) == 3 and odoms[-1].x_m == pytest.approx(0.2, abs=1e-4)
    ctl.on_packet(codec.sys_status_reply(SysStatus(0, 2520, True)))
    status = ctl.status()
    assert status['battery_volts'] == '26.40' and status['brake_on'] is True
    ctl.on_packet(codec.Packet(codec.MOT, codec.MOT_SYSTEM_REPORT, b'\x00'))
    assert ctl.status()['payload_errors'] == 1
    assert ctl.report_age_s() == 0.0


def test_reconnect_restarts_reports_and_releases_brake_when_active():
    ctl, link, clock, _ = make()
    ctl.activate()
    link.sent.clear()
    ctl.on_connect()
    assert (codec.MOT, codec.MOT_SYSTEM_REPORT_REQ) in link.opcodes()
    assert link.opcodes()[-1] == (codec.MOT, codec.MOT_BRAKE_RELEASE)


def test_send_failures_counted_when_port_down():
    ctl, link, clock, _ = make()
    ctl.activate()
    link.up = False
    clock.t += 0.05
    ctl.tick()
    assert ctl.send_failures >= 2


def test_immediate_sends_only_for_the_winning_source_and_rate_limited():
    ctl, link, clock, _ = make()
    ctl.activate()
    ctl.command(TELEOP, 0.1, 0.0)
    link.sent.clear()
    ctl.command(AUTONOMY, 0.3, 0.0)  # locked out by teleop: waits for the tick
    assert link.sent == []
    for _ in range(50):  # a runaway publisher: 50 messages in the same instant
        ctl.command(TELEOP, 0.1, 0.0)
    assert len(link.axis_commands()) <= 2 * 5
    clock.t += 0.1
    link.sent.clear()
    ctl.command(TELEOP, 0.2, 0.0)
    assert len(link.axis_commands()) == 2


def _joystick(ctl, buttons, x=0, y=0):
    ctl.on_packet(codec.Packet(codec.JSTK, codec.JSTK_GET_STATE,
                               struct.pack('>IiiB', 0, x, y, buttons)))


def test_joystick_override_locks_autonomy_out_until_the_hold_passes():
    ctl, link, clock, _ = make()
    ctl.activate()
    ctl.command(AUTONOMY, 0.3, 0.0)
    clock.t += 0.25
    ctl.tick()
    assert (codec.JSTK, codec.JSTK_GET_STATE) in link.opcodes()     # polled while active
    assert ctl.status()['joystick_override'] == 'unknown'
    _joystick(ctl, buttons=1, y=500)
    link.sent.clear()
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert link.axis_commands() == []                 # not even the immediate send
    clock.t += 0.05
    assert ctl.tick().source == 'joystick'
    assert all(velocity(a) == 0.0 for a in link.axis_commands())
    assert ctl.status()['joystick_override'] is True
    _joystick(ctl, buttons=0)                         # let go: held for teleop_hold_s (1 s)
    released = clock.t
    while clock.t < released + 0.95:
        clock.t += 0.05
        ctl.command(AUTONOMY, 0.3, 0.0)
        assert ctl.tick().source == 'joystick'
    clock.t = released + 1.05
    ctl.command(AUTONOMY, 0.3, 0.0)
    assert ctl.tick().source == AUTONOMY and velocity(link.axis_commands()[-2]) > 0.0


def test_no_joystick_polls_when_disabled():
    ctl, link, clock, _ = make(ControllerConfig(mux=CFG.mux, joystick_poll_period_s=0.0))
    ctl.activate()
    for _ in range(10):
        clock.t += 0.05
        ctl.tick()
    assert (codec.JSTK, codec.JSTK_GET_STATE) not in link.opcodes()
