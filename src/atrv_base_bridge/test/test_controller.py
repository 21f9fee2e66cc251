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
    assert codec.brake(True) in link.sent          # held by the brake, not the decel ramp
    clock.t += 0.05
    ctl.command(TELEOP, 0.4, 0.0)
    ctl.tick()
    assert all(a.speed_raw == 0 for a in link.axis_commands())
    assert ctl.last_output.source == 'e_stop'
    link.sent.clear()
    ctl.set_e_stop(False)
    assert codec.brake(False) in link.sent
    clock.t += 0.05
    ctl.command(TELEOP, 0.4, 0.0)
    assert ctl.last_output.source == TELEOP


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
    assert link.opcodes()[-1] == (codec.MOT, codec.MOT_BRAKE_SET)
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
