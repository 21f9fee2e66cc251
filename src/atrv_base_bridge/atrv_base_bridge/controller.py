"""The base bridge's brain, without ROS: mux + set-point resend + odometry + controller state.

Given a packet transport (`send(packet) -> bool`, `connected`) and a monotonic clock from
outside. The node calls `command()` / `set_e_stop()` from its subscriptions, `tick()` from a
timer at `resend_period_s`, and the link's reader thread calls `on_packet()` / `on_connect()`.

Safety rules that live here:
- while active the current set point goes out every tick (the rFLEX stops by itself when move
  commands cease), and a new command goes out at once;
- no fresh command within the source's timeout -> zero (the mux decides);
- e-stop sends zero immediately and sets the brake (released with it); deactivate sends zero
  and sets the brake; shutdown runs the
  reference's full stop sequence;
- joystick override (JSTK_GET_STATE polled, button bit 0): the rFLEX then ignores the host, so
  the bridge sends zero and reports the source 'joystick' until `teleop_hold_s` after the
  button is let go; autonomy cannot take the base back before that.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from atrv_base_bridge import codec
from atrv_base_bridge.codec import (
    AXIS_ROTATION,
    AXIS_TRANSLATION,
    DioReport,
    JoystickState,
    MotorReport,
    Packet,
    RflexPayloadError,
    SysStatus,
)
from atrv_base_bridge.conversions import RflexScale, axis_command, battery_volts
from atrv_base_bridge.mux import CommandMux, MuxConfig, MuxOutput
from atrv_base_bridge.odometry import OdometryConfig, OdometryEstimate, OdometryIntegrator


class PacketTransport(Protocol):
    connected: bool

    def send(self, packet: Packet) -> bool: ...


@dataclass(frozen=True)
class ControllerConfig:
    scale: RflexScale = field(default_factory=RflexScale)
    mux: MuxConfig = field(default_factory=MuxConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    resend_period_s: float = 0.05
    # commands from the winning source go out at once, at most this often (token bucket)
    max_immediate_rate_hz: float = 100.0
    report_period_s: float = 0.1
    dio_report_period_s: float = 0.1
    status_period_s: float = 1.0
    joystick_poll_period_s: float = 0.2   # 0: the base has no joystick, never poll
    trans_torque_raw: int = 30000
    rot_torque_raw: int = 35000
    zero_speed_workaround: bool = False
    tx_stuffing: bool = True


@dataclass
class BaseState:
    """What the controller told us last (None until it said)."""

    battery_volts: float | None = None
    brake_on: bool | None = None
    dio: dict[int, int] = field(default_factory=dict)
    last_report_s: float | None = None
    reports_rx: int = 0
    status_rx: int = 0
    payload_errors: int = 0
    ignored_packets: int = 0
    joystick_override: bool | None = None   # None until the base answered a JSTK poll
    joystick_released_s: float | None = None
    joystick_rx: int = 0


_BURST = 5.0
JOYSTICK = 'joystick'   # the active source while the rFLEX's own joystick drives


class BaseController:
    def __init__(self, config: ControllerConfig, clock: Callable[[], float] = time.monotonic,
                 on_odometry: Callable[[OdometryEstimate], None] | None = None) -> None:
        self.config = config
        self.clock = clock
        self.mux = CommandMux(config.mux)
        self.odometry = OdometryIntegrator(config.scale, config.odometry)
        self.state = BaseState()
        self.active = False
        self.last_output = MuxOutput('none', 0.0, 0.0)
        self.setpoints_sent = 0
        self.send_failures = 0
        self._link: PacketTransport | None = None
        self._on_odometry = on_odometry
        self._lock = threading.Lock()  # state + odometry (reader thread vs node thread)
        self._last_send_s = -1e9
        self._last_status_poll_s = -1e9
        self._last_joystick_poll_s = -1e9
        self._tokens = _BURST
        self._tokens_s = clock()

    def attach(self, link: PacketTransport) -> None:
        self._link = link

    # -- outgoing ------------------------------------------------------------------------------
    def _send(self, packet: Packet) -> bool:
        if self._link is None:
            return False
        ok = self._link.send(packet)
        if not ok:
            self.send_failures += 1
        return ok

    def _axis_packet(self, axis: int, velocity: float) -> Packet:
        cfg = self.config
        if axis == AXIS_TRANSLATION:
            accel, torque = cfg.mux.max_accel_mps2, cfg.trans_torque_raw
        else:
            accel, torque = cfg.mux.max_turn_accel_radps2, cfg.rot_torque_raw
        cmd = axis_command(axis, velocity, accel, torque, cfg.scale,
                           zero_speed_workaround=cfg.zero_speed_workaround)
        if not cfg.tx_stuffing:
            cmd = codec.avoid_escape_bytes(cmd)
        return codec.axis_set_dir(cmd)

    def _send_setpoint(self, out: MuxOutput, now_s: float) -> None:
        """Translation first, then rotation, as every rFLEX driver does."""
        self._send(self._axis_packet(AXIS_TRANSLATION, out.v_mps))
        self._send(self._axis_packet(AXIS_ROTATION, out.w_radps))
        self.last_output = out
        self.setpoints_sent += 1
        self._last_send_s = now_s

    def _send_zero(self, now_s: float) -> None:
        self._send_setpoint(self.mux.stop(now_s), now_s)

    def start_reports(self) -> None:
        """Reference start-up sequence: reports on, defaults, a zero set point, a status poll."""
        cfg = self.config
        self._send(codec.report_request(int(round(cfg.report_period_s * 1e6)), 0b11))
        if cfg.dio_report_period_s > 0:
            self._send(codec.dio_reports_request(int(round(cfg.dio_report_period_s * 1e6))))
        self._send(codec.set_defaults())
        now = self.clock()
        self._send_setpoint(MuxOutput('none', 0.0, 0.0), now)
        self._send(codec.sys_status_poll())
        self._last_status_poll_s = now

    def on_connect(self) -> None:
        """The port is (back) up: the controller may have lost our report request."""
        self.start_reports()
        if self.active:
            self._send(codec.brake(False))

    def activate(self) -> None:
        now = self.clock()
        self.mux.stop(now)
        self._send(codec.brake(False))
        self._send_zero(now)
        self.active = True

    def deactivate(self) -> None:
        """Stop the base and hold it with the brake; commands are ignored until activate."""
        self.active = False
        self._send_zero(self.clock())
        self._send(codec.brake(True))

    def shutdown(self) -> None:
        """Reference §3.4: zero speed, defaults, reports off, DIO off, sonar off, brake on."""
        self.active = False
        self._send_zero(self.clock())
        self._send(codec.set_defaults())
        self._send(codec.report_request(0, 0))
        self._send(codec.dio_reports_request(0))
        self._send(codec.sonar_run(False))
        self._send(codec.brake(True))

    # -- inputs from the node ------------------------------------------------------------------
    def command(self, source: str, v_mps: float, w_radps: float) -> bool:
        """A velocity command from `source`; False if rejected (non-finite).

        If `source` is the one driving, the new set point goes out at once (not at the next
        tick), rate-limited so a runaway publisher cannot flood the controller.
        """
        now = self.clock()
        accepted = self.mux.offer(source, v_mps, w_radps, now)
        if accepted and self.active and not self.joystick_holds(now) \
                and self.mux.select(now)[0] == source and self._take(now):
            self._send_setpoint(self.mux.output(now), now)
        return accepted

    def joystick_holds(self, now_s: float) -> bool:
        """The joystick drives (button held), or was let go less than teleop_hold_s ago."""
        with self._lock:
            st = self.state
            if st.joystick_override:
                return True
            released = st.joystick_released_s
        return released is not None and now_s - released < self.config.mux.teleop_hold_s

    def _take(self, now_s: float) -> bool:
        rate = self.config.max_immediate_rate_hz
        self._tokens = min(_BURST, self._tokens + (now_s - self._tokens_s) * rate)
        self._tokens_s = now_s
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False

    def set_e_stop(self, active: bool) -> None:
        """Latch: zero at once and set the brake (the controller's own deceleration ramp would
        let a base at drive-away speed roll on for a second); release lifts the brake."""
        was = self.mux.e_stopped
        self.mux.set_e_stop(active)
        if active and not was and self.active:
            now = self.clock()
            self._send_setpoint(self.mux.output(now), now)
            self._send(codec.brake(True))
        elif was and not active and self.active:
            self._send(codec.brake(False))

    def tick(self) -> MuxOutput:
        """Resend the current set point (zero when nothing valid is fresh) and poll status."""
        now = self.clock()
        cfg = self.config
        if not self.active:
            return self.mux.stop(now)
        if cfg.joystick_poll_period_s > 0 and \
                now - self._last_joystick_poll_s >= cfg.joystick_poll_period_s:
            self._send(codec.joystick_poll())
            self._last_joystick_poll_s = now
        if self.joystick_holds(now):
            # the controller ignores us meanwhile; zero keeps the base from jumping to an old
            # autonomy command when the joystick lets go
            self.mux.stop(now)
            self._send_setpoint(MuxOutput(JOYSTICK, 0.0, 0.0), now)
        else:
            self._send_setpoint(self.mux.output(now), now)
        if now - self._last_status_poll_s >= cfg.status_period_s:
            self._send(codec.sys_status_poll())
            self._last_status_poll_s = now
        return self.last_output

    # -- inputs from the link (reader thread) --------------------------------------------------
    def on_packet(self, packet: Packet) -> None:
        try:
            message = codec.parse_from_base(packet)
        except RflexPayloadError:
            with self._lock:
                self.state.payload_errors += 1
            return
        estimate = None
        with self._lock:
            if isinstance(message, MotorReport):
                self.state.reports_rx += 1
                self.state.last_report_s = self.clock()
                if self.odometry.update(message):
                    estimate = self.odometry.estimate()
            elif isinstance(message, SysStatus):
                self.state.status_rx += 1
                self.state.battery_volts = battery_volts(message.volts_raw)
                self.state.brake_on = message.brake_on
            elif isinstance(message, DioReport):
                self.state.dio[message.address] = message.state
            elif isinstance(message, JoystickState):
                st = self.state
                override = bool(message.buttons & 1)
                if st.joystick_override and not override:
                    st.joystick_released_s = self.clock()
                st.joystick_override = override
                st.joystick_rx += 1
            else:
                self.state.ignored_packets += 1
        if estimate is not None and self._on_odometry is not None:
            self._on_odometry(estimate)

    # -- reporting -----------------------------------------------------------------------------
    def report_age_s(self) -> float | None:
        with self._lock:
            last = self.state.last_report_s
        return None if last is None else self.clock() - last

    def status(self) -> dict[str, object]:
        with self._lock:
            st = self.state
            values: dict[str, object] = {
                'battery_volts': 'unknown' if st.battery_volts is None
                else f'{st.battery_volts:.2f}',
                'brake_on': 'unknown' if st.brake_on is None else st.brake_on,
                'bumpers': f'0x{st.dio.get(0x40, 0):04x}' if 0x40 in st.dio else 'unknown',
                'reports_rx': st.reports_rx,
                'status_rx': st.status_rx,
                'payload_errors': st.payload_errors,
                'odom_jumps_rejected': self.odometry.stats.jumps_rejected,
                'joystick_override': 'unknown' if st.joystick_override is None
                else st.joystick_override,
                'joystick_replies': st.joystick_rx,
            }
        values.update({
            'active_source': self.last_output.source,
            'setpoint_v_mps': f'{self.last_output.v_mps:.3f}',
            'setpoint_w_radps': f'{self.last_output.w_radps:.3f}',
            'e_stop': self.mux.e_stopped,
            'commands_rejected_non_finite': self.mux.stats.rejected_non_finite,
            'commands_clamped': self.mux.stats.clamped,
            'setpoints_sent': self.setpoints_sent,
            'send_failures': self.send_failures,
        })
        return values
