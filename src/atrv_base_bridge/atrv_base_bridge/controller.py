"""The base bridge's brain, without ROS: mux + set-point resend + odometry + controller state.

Given a packet transport (`send(packet) -> bool`, `connected`) and a monotonic clock from
outside. The node calls `command()` / `set_e_stop()` from its subscriptions, `tick()` from a
timer at `resend_period_s`, and the link's reader thread calls `on_packet()` / `on_connect()`.

Safety rules that live here:
- while active the current set point goes out every tick (the rFLEX stops by itself when move
  commands cease), and a new command goes out at once;
- no fresh command within the source's timeout -> zero (the mux decides);
- a stop (e-stop, a bumper, a lost link) commands zero at once at the e-stop deceleration
  (the rFLEX ramps to the commanded speed at the accel field we send), never the brake first:
  what the brake does to a moving base is not documented (it may only disable the drive and
  let the base coast). The brake follows once odometry says the base is still, or
  `e_stop_brake_timeout_s` after the stop began, whichever is first; it stays set while the
  e-stop or a bumper latch holds, through activate and reconnects;
- a pressed bumper (DIO address 0x40) stops the base like an e-stop (`bumper_stop`) and,
  with `bumper_latch`, latches until the e-stop is released (/e_stop false) with the bumper
  clear;
- no report from the rFLEX for `link_lost_s` (or the port down) is a lost link: zero at the
  e-stop deceleration and the source `link_lost` until reports return; what was commanded
  before is forgotten;
- deactivate stops the base the same way (zero at the e-stop deceleration, then the brake);
  shutdown runs the reference's full stop sequence (brake at once: the port closes next);
- joystick override (JSTK_GET_STATE polled, button bit 0): the rFLEX then ignores the host, so
  the bridge sends zero and reports the source 'joystick' until `teleop_hold_s` after the
  button is let go; autonomy cannot take the base back before that.
"""

from __future__ import annotations

import math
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
from atrv_base_bridge.mux import E_STOP, CommandMux, MuxConfig, MuxOutput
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
    e_stop_decel_mps2: float = 2.0
    e_stop_turn_decel_radps2: float = 4.0
    e_stop_brake_timeout_s: float = 1.5
    # odometry below both, on a report after the stop began, counts as stopped
    stopped_speed_mps: float = 0.02
    stopped_turn_radps: float = 0.03
    bumper_stop: bool = True
    bumper_latch: bool = True
    link_lost_s: float = 0.5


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
    moving: bool | None = None          # from the last complete report period
    last_still_s: float | None = None   # host time of the last report that showed no motion
    report_gap_max_s: float = 0.0       # largest gap between reports, host clock
    rflex_report_gap_max_s: float = 0.0  # the same from the rFLEX's own timestamps
    last_report_ts_ms: int | None = None


@dataclass
class StopRecord:
    """The last stop that holds the base (e-stop or bumper): when, why, and how the brake came."""

    cause: str = ''
    started_s: float | None = None
    brake_after_s: float | None = None
    brake_reason: str = ''      # 'stopped' (odometry still) or 'timeout'


_BURST = 5.0
JOYSTICK = 'joystick'   # the active source while the rFLEX's own joystick drives
BUMPER = 'bumper'       # the active source while a bumper holds the base
LINK_LOST = 'link_lost'  # ... while no reports arrive from the rFLEX
BUMPER_ADDRESS = 0x40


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
        self.stop_record = StopRecord()
        self.bumper_latched = False
        self.bumper_stops = 0
        self.link_losses = 0
        self._link: PacketTransport | None = None
        self._on_odometry = on_odometry
        self._lock = threading.Lock()  # state + odometry (reader thread vs node thread)
        self._last_send_s = -1e9
        self._last_status_poll_s = -1e9
        self._last_joystick_poll_s = -1e9
        self._tokens = _BURST
        self._tokens_s = clock()
        self._brake_set = False          # we told the controller to hold the brake
        self._link_lost = False
        self._bumper_was_pressed = False
        self._last_pose: tuple[float, float, float, float] | None = None  # x, y, yaw, t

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

    def _axis_packet(self, axis: int, velocity: float, stopping: bool = False) -> Packet:
        cfg = self.config
        if axis == AXIS_TRANSLATION:
            accel = cfg.e_stop_decel_mps2 if stopping else cfg.mux.max_accel_mps2
            torque = cfg.trans_torque_raw
        else:
            accel = cfg.e_stop_turn_decel_radps2 if stopping else cfg.mux.max_turn_accel_radps2
            torque = cfg.rot_torque_raw
        cmd = axis_command(axis, velocity, accel, torque, cfg.scale,
                           zero_speed_workaround=cfg.zero_speed_workaround)
        if not cfg.tx_stuffing:
            cmd = codec.avoid_escape_bytes(cmd)
        return codec.axis_set_dir(cmd)

    def _send_setpoint(self, out: MuxOutput, now_s: float, stopping: bool = False) -> None:
        """Translation first, then rotation, as every rFLEX driver does."""
        self._send(self._axis_packet(AXIS_TRANSLATION, out.v_mps, stopping))
        self._send(self._axis_packet(AXIS_ROTATION, out.w_radps, stopping))
        self.last_output = out
        self.setpoints_sent += 1
        self._last_send_s = now_s

    def _send_zero(self, now_s: float) -> None:
        self._send_setpoint(self.mux.stop(now_s), now_s)

    def _set_brake(self, on: bool) -> None:
        self._brake_set = on
        self._send(codec.brake(on))

    def start_reports(self) -> None:
        """Reference start-up sequence: reports on, defaults, a zero set point, a status poll."""
        cfg = self.config
        self._send(codec.report_request(int(round(cfg.report_period_s * 1e6)), 0b11))
        if cfg.dio_report_period_s > 0:
            self._send(codec.dio_reports_request(int(round(cfg.dio_report_period_s * 1e6))))
        self._send(codec.set_defaults())
        now = self.clock()
        self._send_setpoint(MuxOutput('none', 0.0, 0.0), now, stopping=self.holding())
        self._send(codec.sys_status_poll())
        self._last_status_poll_s = now

    def on_connect(self) -> None:
        """The port is (back) up: the controller may have lost our report request and our brake
        state; the brake is released only when nothing latched holds the base."""
        self.start_reports()
        if self.active:
            self._set_brake(self.holding())

    def holding(self) -> bool:
        """The e-stop, a bumper latch or a pressed bumper holds the base: brake on (once it is
        still), nothing drives."""
        return self.mux.e_stopped or self.bumper_latched \
            or (self.config.bumper_stop and self.bumper_pressed())

    def activate(self) -> None:
        now = self.clock()
        self.mux.stop(now)
        if self.holding():
            self._set_brake(True)
            self._send_setpoint(MuxOutput(self._stop_cause(now) or 'none', 0.0, 0.0), now,
                                stopping=True)
        else:
            self._set_brake(False)
            self._send_zero(now)
        self.active = True

    def deactivate(self) -> None:
        """Stop the base as the e-stop does (the brake follows in `tick`); commands are ignored
        until activate."""
        self.active = False
        now = self.clock()
        self.mux.stop(now)
        if not self._brake_set:
            self._begin_stop('deactivate', now)
        self._send_setpoint(MuxOutput('none', 0.0, 0.0), now, stopping=True)

    def shutdown(self) -> None:
        """Reference §3.4: zero speed, defaults, reports off, DIO off, sonar off, brake on."""
        self.active = False
        self._send_zero(self.clock())
        self._send(codec.set_defaults())
        self._send(codec.report_request(0, 0))
        self._send(codec.dio_reports_request(0))
        self._send(codec.sonar_run(False))
        self._set_brake(True)

    # -- inputs from the node ------------------------------------------------------------------
    def command(self, source: str, v_mps: float, w_radps: float) -> bool:
        """A velocity command from `source`; False if rejected (non-finite).

        If `source` is the one driving, the new set point goes out at once (not at the next
        tick), rate-limited so a runaway publisher cannot flood the controller.
        """
        now = self.clock()
        accepted = self.mux.offer(source, v_mps, w_radps, now)
        if accepted and self.active and self._stop_cause(now) is None \
                and not self.joystick_holds(now) \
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
        """Latch: zero at once at the e-stop deceleration; the brake follows (`tick`).

        A release (even of an e-stop that was not set) also clears a bumper latch whose bumper
        is no longer pressed; the brake is released once nothing latched holds the base."""
        was = self.mux.e_stopped
        self.mux.set_e_stop(active)
        now = self.clock()
        if active and not was and self.active:
            self._begin_stop(E_STOP, now)
            self._send_setpoint(MuxOutput(E_STOP, 0.0, 0.0), now, stopping=True)
        elif not active:
            if self.bumper_latched and not self.bumper_pressed():
                self.bumper_latched = False
                self.mux.stop(now)
            if self.active and not self.holding() and self._brake_set:
                self._set_brake(False)

    def bumper_pressed(self) -> bool:
        with self._lock:
            return bool(self.state.dio.get(BUMPER_ADDRESS, 0))

    def _begin_stop(self, cause: str, now_s: float) -> None:
        self.stop_record = StopRecord(cause=cause, started_s=now_s)

    def _stop_cause(self, now_s: float) -> str | None:
        """Why the base must stand now (highest first), or None when the mux may drive."""
        if self.mux.e_stopped:
            return E_STOP
        if self.bumper_latched or (self.config.bumper_stop and self.bumper_pressed()):
            return BUMPER
        if self._link_lost:
            return LINK_LOST
        return None

    def _update_bumper(self, now_s: float) -> None:
        pressed = self.bumper_pressed()
        if pressed and not self._bumper_was_pressed and self.config.bumper_stop:
            self.bumper_stops += 1
            if not self.mux.e_stopped and self.active:
                self._begin_stop(BUMPER, now_s)
            if self.config.bumper_latch:
                self.bumper_latched = True
            self.mux.stop(now_s)
        elif not pressed and self._bumper_was_pressed and self.config.bumper_stop \
                and not self.bumper_latched:
            self.mux.stop(now_s)   # only commands sent after the bumper let go may drive
            if self.active and not self.holding() and self._brake_set:
                self._set_brake(False)
        self._bumper_was_pressed = pressed

    def _update_link(self, now_s: float) -> None:
        age = self.report_age_s()
        connected = self._link is not None and self._link.connected
        lost = not connected or (age is not None and age > self.config.link_lost_s)
        if lost and not self._link_lost:
            self.link_losses += 1
        if lost != self._link_lost:
            self.mux.stop(now_s)   # neither before nor during the loss may a command resume
        self._link_lost = lost

    def _maybe_brake(self, now_s: float) -> None:
        """Brake once the base is still (odometry after the stop began) or at the timeout."""
        rec = self.stop_record
        if self._brake_set or rec.started_s is None or rec.brake_after_s is not None:
            return
        with self._lock:
            still_s = self.state.last_still_s
        if still_s is not None and still_s > rec.started_s:
            rec.brake_reason = 'stopped'
        elif now_s - rec.started_s >= self.config.e_stop_brake_timeout_s:
            rec.brake_reason = 'timeout'
        else:
            return
        rec.brake_after_s = now_s - rec.started_s
        self._set_brake(True)

    def tick(self) -> MuxOutput:
        """Resend the current set point (zero when nothing valid is fresh) and poll status."""
        now = self.clock()
        cfg = self.config
        if not self.active:
            self._maybe_brake(now)    # after a deactivate: once still, or at the timeout
            return self.mux.stop(now)
        self._update_bumper(now)
        self._update_link(now)
        if cfg.joystick_poll_period_s > 0 and \
                now - self._last_joystick_poll_s >= cfg.joystick_poll_period_s:
            self._send(codec.joystick_poll())
            self._last_joystick_poll_s = now
        cause = self._stop_cause(now)
        if cause is not None:
            self.mux.stop(now)
            self._send_setpoint(MuxOutput(cause, 0.0, 0.0), now, stopping=True)
            if cause in (E_STOP, BUMPER):
                self._maybe_brake(now)
        elif self.joystick_holds(now):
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
    def _note_report(self, message: MotorReport, now_s: float) -> None:
        st = self.state
        if st.last_report_s is not None and message.axis == AXIS_TRANSLATION:
            st.report_gap_max_s = max(st.report_gap_max_s, now_s - st.last_report_s)
            if st.last_report_ts_ms is not None:
                gap_ms = (message.timestamp - st.last_report_ts_ms) & 0xFFFFFFFF
                st.rflex_report_gap_max_s = max(st.rflex_report_gap_max_s, gap_ms / 1000.0)
        if message.axis == AXIS_TRANSLATION:
            st.last_report_ts_ms = message.timestamp
        st.reports_rx += 1
        st.last_report_s = now_s

    def _note_motion(self, estimate: OdometryEstimate, now_s: float) -> None:
        """Still = the reported velocities and the pose change since the last period both
        below the thresholds."""
        cfg, st = self.config, self.state
        moving = abs(estimate.v_mps) > cfg.stopped_speed_mps \
            or abs(estimate.w_radps) > cfg.stopped_turn_radps
        last = self._last_pose
        if last is not None and now_s > last[3]:
            dt = now_s - last[3]
            step = math.hypot(estimate.x_m - last[0], estimate.y_m - last[1])
            turn = abs(math.remainder(estimate.yaw_rad - last[2], math.tau))
            moving = moving or step > cfg.stopped_speed_mps * dt \
                or turn > cfg.stopped_turn_radps * dt
        self._last_pose = (estimate.x_m, estimate.y_m, estimate.yaw_rad, now_s)
        st.moving = moving
        if not moving:
            st.last_still_s = now_s

    def on_packet(self, packet: Packet) -> None:
        try:
            message = codec.parse_from_base(packet)
        except RflexPayloadError:
            with self._lock:
                self.state.payload_errors += 1
            return
        estimate = None
        with self._lock:
            now = self.clock()
            if isinstance(message, MotorReport):
                self._note_report(message, now)
                if self.odometry.update(message):
                    estimate = self.odometry.estimate()
                    self._note_motion(estimate, now)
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
                    st.joystick_released_s = now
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

    def take_report_gaps(self) -> tuple[float, float]:
        """(host, rFLEX-clock) largest gap between reports since the last call; resets both."""
        with self._lock:
            st = self.state
            gaps = (st.report_gap_max_s, st.rflex_report_gap_max_s)
            st.report_gap_max_s = st.rflex_report_gap_max_s = 0.0
        return gaps

    def status(self) -> dict[str, object]:
        rec = self.stop_record
        with self._lock:
            st = self.state
            values: dict[str, object] = {
                'battery_volts': 'unknown' if st.battery_volts is None
                else f'{st.battery_volts:.2f}',
                'brake_on': 'unknown' if st.brake_on is None else st.brake_on,
                'bumpers': f'0x{st.dio.get(BUMPER_ADDRESS, 0):04x}'
                if BUMPER_ADDRESS in st.dio else 'unknown',
                'reports_rx': st.reports_rx,
                'status_rx': st.status_rx,
                'payload_errors': st.payload_errors,
                'odom_jumps_rejected': self.odometry.stats.jumps_rejected,
                'joystick_override': 'unknown' if st.joystick_override is None
                else st.joystick_override,
                'joystick_replies': st.joystick_rx,
                'moving': 'unknown' if st.moving is None else st.moving,
            }
        values.update({
            'active_source': self.last_output.source,
            'setpoint_v_mps': f'{self.last_output.v_mps:.3f}',
            'setpoint_w_radps': f'{self.last_output.w_radps:.3f}',
            'e_stop': self.mux.e_stopped,
            'bumper_latched': self.bumper_latched,
            'bumper_stops': self.bumper_stops,
            'link_lost': self._link_lost,
            'link_losses': self.link_losses,
            'brake_commanded': self._brake_set,
            'last_stop_cause': rec.cause or 'none',
            'last_stop_brake_after_s': 'pending' if rec.started_s is not None
            and rec.brake_after_s is None else
            ('none' if rec.brake_after_s is None else f'{rec.brake_after_s:.3f}'),
            'last_stop_brake_reason': rec.brake_reason or 'none',
            'commands_rejected_non_finite': self.mux.stats.rejected_non_finite,
            'commands_clamped': self.mux.stats.clamped,
            'setpoints_sent': self.setpoints_sent,
            'send_failures': self.send_failures,
        })
        return values
