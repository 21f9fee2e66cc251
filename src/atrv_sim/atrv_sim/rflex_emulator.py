"""An rFLEX motor controller on a pseudo-terminal, driving a `BasePlant`.

What the firmware does, as far as the host can tell (docs/hardware-protocols.md):
- parses host packets with its own unstuffing and unpacking, written apart from the driver's
  codec (atrv_base_bridge.codec) so a bug in one cannot hide in the other; both are pinned to
  the reference's example packet bytes in their tests;
- MOT_AXIS_SET_DIR sets a per-axis target; the applied velocity ramps toward it at the
  commanded acceleration and goes to `plant.drive(v, w)` every cycle;
- its own failsafe: no move command for `command_timeout_s` -> target zero, reached at the
  last commanded acceleration (the interval and ramp are undocumented; these are our guesses);
- brake: set/release by command (on at power-up). What the real brake does to a moving base is
  not documented, so its meaning is configurable: `brake_stops_motion` true, it stops the base
  at once (the plant gets zero); false, it only disables the drive and the base coasts down at
  `coast_decel_mps2` / `coast_decel_radps2`. Either way commands do not drive while it is on;
- MOT_SYSTEM_REPORT_REQ: one report per requested axis every period, translation first,
  positions from `plant.wheel_odometry()`; DIO_REPORTS_REQ: bumper reports (address 0x40,
  bit 0 front, bit 1 rear: the plant's `bumpers()` if it has one, or'd with `set_bumpers`), a
  DIO_UPDATE at once when the state changes; SYS_STATUS poll:
  timestamp, battery, brake; JSTK_GET_STATE: the joystick (x, y in thousandths of full
  deflection, buttons).
- joystick override (`set_joystick`): while its button 0 is held the joystick drives and host
  move commands are ignored, as the reference says of the real controller.
Faults: garbage bytes, dropped replies, the port closing and coming back.

It never steps the plant: its owner does (rflex_emulator_main steps a KinematicBase, the MuJoCo
world steps physics).
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from atrv_common.params import ParamSpec
from atrv_sim.plant import BasePlant
from atrv_sim.pty_device import PtyDevice
from atrv_sim.workers import GapMeter, Workers

_ESC, _STX, _ETX = 0x1B, 0x02, 0x03


class _Op:
    """The reference's port and opcode numbers."""

    SYS, MOT, JSTK, SONAR, DIO = 1, 2, 3, 4, 5
    SYS_STATUS = 1
    JSTK_GET_STATE = 0
    MOT_AXIS_SET_DIR, MOT_SET_DEFAULTS, MOT_BRAKE_SET, MOT_BRAKE_RELEASE = 7, 10, 11, 12
    MOT_SYSTEM_REPORT, MOT_SYSTEM_REPORT_REQ = 33, 34
    SONAR_RUN = 0
    DIO_REPORTS_REQ, DIO_REPORT, DIO_UPDATE = 0, 1, 3


_BUMPER_ADDRESS = 0x40


@dataclass(frozen=True)
class RflexEmulatorConfig:
    distance_units_per_m: float = 143214.0
    angle_units_per_rad: float = 37781.0
    command_timeout_s: float = 0.5
    battery_volts: float = 26.4
    brake_on_at_start: bool = True
    cycle_s: float = 0.005
    stuff_replies: bool = True
    # used when a command carries accel 0 (the controller's defaults)
    default_accel_mps2: float = 0.7
    default_accel_radps2: float = 2.6
    # the joystick's full deflection (x turns, y drives)
    joystick_full_speed_mps: float = 0.5
    joystick_full_turn_radps: float = 1.0
    brake_stops_motion: bool = True
    coast_decel_mps2: float = 0.5
    coast_decel_radps2: float = 1.0


# The brake's parameters, shared by the nodes that run this emulator.
RFLEX_BRAKE_PARAM_SPECS = (
    ParamSpec('brake_stops_motion', 'bool', True,
              "the rFLEX brake stops a moving base at once (true) or only disables the drive "
              "so the base coasts (false): the reference does not say which"),
    ParamSpec('coast_decel_mps2', 'double', 0.5,
              'deceleration of a base coasting with the drive disabled', min=0.01, max=10.0),
    ParamSpec('coast_decel_radps2', 'double', 1.0, 'the same for turning', min=0.01,
              max=20.0),
)


def rflex_brake_config(values: dict) -> dict:
    """RflexEmulatorConfig keyword arguments from the RFLEX_BRAKE_PARAM_SPECS values."""
    return {spec.name: values[spec.name] for spec in RFLEX_BRAKE_PARAM_SPECS}


@dataclass
class RflexEmulatorStats:
    bytes_rx: int = 0
    packets_rx: int = 0
    checksum_errors: int = 0
    framing_errors: int = 0
    unknown_packets: int = 0
    axis_commands: int = 0
    axis_commands_ignored: int = 0      # host move commands while the joystick drives
    zero_commands: int = 0
    joystick_polls: int = 0
    joystick_override: bool = False
    reports_tx: int = 0
    status_replies: int = 0
    replies_dropped: int = 0
    failsafe_stops: int = 0
    garbage_injected: int = 0
    port_closures: int = 0
    brake_on: bool = True
    brake_stops_motion: bool = True
    bumpers: int = 0
    dio_updates: int = 0
    port_open: bool = True
    target_v_mps: float = 0.0
    target_w_radps: float = 0.0
    applied_v_mps: float = 0.0
    applied_w_radps: float = 0.0
    report_period_us: int = 0
    report_mask: int = 0

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


class _HostFrameReader:
    """Unstuffs the host's byte stream into (port, id, opcode, data) tuples."""

    def __init__(self, stats: RflexEmulatorStats) -> None:
        self.stats = stats
        self.buf: bytearray | None = None
        self.esc = False

    def feed(self, data: bytes) -> list[tuple[int, int, int, bytes]]:
        frames = []
        for b in data:
            if not self.esc:
                if b == _ESC:
                    self.esc = True
                elif self.buf is not None:
                    self.buf.append(b)
                continue
            self.esc = False
            if b == _STX:
                if self.buf is not None:
                    self.stats.framing_errors += 1
                self.buf = bytearray()
            elif self.buf is None:
                self.esc = b == _ESC
            elif b == 0x00:
                self.buf.append(_ESC)
            elif b == 0x01:
                pass
            elif b == _ETX:
                frame, self.buf = self.buf, None
                parsed = self._check(frame)
                if parsed is not None:
                    frames.append(parsed)
            else:
                self.stats.framing_errors += 1
                self.buf = None
                self.esc = b == _ESC
        return frames

    def _check(self, frame: bytearray) -> tuple[int, int, int, bytes] | None:
        if len(frame) < 5 or frame[3] != len(frame) - 5:
            self.stats.framing_errors += 1
            return None
        xor = 0
        for b in frame[:-1]:
            xor ^= b
        if xor != frame[-1]:
            self.stats.checksum_errors += 1
            return None
        self.stats.packets_rx += 1
        return frame[0], frame[1], frame[2], bytes(frame[4:-1])


def _frame(port: int, seq: int, opcode: int, data: bytes, stuff: bool) -> bytes:
    body = bytes((port, seq, opcode, len(data))) + data
    xor = 0
    for b in body:
        xor ^= b
    inner = body + bytes((xor,))
    if stuff:
        inner = inner.replace(b'\x1b', b'\x1b\x00').replace(b'\x7c', b'\x7c\x1b\x01')
    return b'\x1b\x02' + inner + b'\x1b\x03'


@dataclass
class _Axis:
    target: float = 0.0   # SI velocity
    applied: float = 0.0
    accel: float = 0.0    # SI accel
    torque: int = 0


CommandListener = Callable[[float, float, float], None]  # (t_monotonic, v_mps, w_radps)


@dataclass
class RflexEmulator:
    device: PtyDevice
    plant: BasePlant
    config: RflexEmulatorConfig = field(default_factory=RflexEmulatorConfig)
    on_command: CommandListener | None = None

    def __post_init__(self) -> None:
        self.stats = RflexEmulatorStats(brake_on=self.config.brake_on_at_start,
                                        brake_stops_motion=self.config.brake_stops_motion)
        self._reader = _HostFrameReader(self.stats)
        self._axes = (_Axis(accel=self.config.default_accel_mps2),
                      _Axis(accel=self.config.default_accel_radps2))
        self._lock = threading.RLock()
        self._workers = Workers()
        self._stop = self._workers.stop_event
        self.loop_gaps = GapMeter()   # the firmware loop's longest pause (cycle_s nominal)
        self._t0 = time.monotonic()
        self._last_move_s = -math.inf
        self._failsafe_tripped = True
        self._report_period_s = 0.0
        self._report_mask = 0
        self._next_report_s = 0.0
        self._dio_period_s = 0.0
        self._next_dio_s = 0.0
        self._drop_replies = False
        self._seq = 0
        self._joystick = (0.0, 0.0)   # (forward, turn) deflection in [-1, 1]
        self._forced_bumpers = 0

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> None:
        self._workers.start((self._run, 'rflex-emulator'))

    def stop(self) -> None:
        self._workers.stop()
        self.plant.drive(0.0, 0.0)

    # -- faults --------------------------------------------------------------------------------
    def inject_garbage(self, data: bytes) -> None:
        with self._lock:
            self.stats.garbage_injected += len(data)
            self.device.write(data)

    def set_drop_replies(self, drop: bool) -> None:
        with self._lock:
            self._drop_replies = drop

    def set_joystick(self, override: bool, forward: float = 0.0, turn: float = 0.0) -> None:
        """Someone holds the joystick's button 0 (override) with this deflection ([-1, 1])."""
        with self._lock:
            self.stats.joystick_override = bool(override)
            self._joystick = (max(-1.0, min(1.0, forward)), max(-1.0, min(1.0, turn)))
            if not override:
                for axis in self._axes:
                    axis.target = 0.0

    def set_bumpers(self, state: int) -> None:
        """Bumper bits held pressed from outside (a test's finger), or'd with the plant's."""
        with self._lock:
            self._forced_bumpers = int(state) & 0xFFFF

    def close_port(self) -> None:
        with self._lock:
            self.device.close()
            self.stats.port_open = False
            self.stats.port_closures += 1

    def reopen_port(self) -> None:
        with self._lock:
            self.device.reopen()
            self.stats.port_open = True
            self._reader = _HostFrameReader(self.stats)

    # -- the firmware loop ---------------------------------------------------------------------
    def _now(self) -> float:
        return time.monotonic()

    def _timestamp_ms(self) -> int:
        return int((self._now() - self._t0) * 1000) & 0xFFFFFFFF

    def _run(self) -> None:
        last = self._now()
        while not self._stop.is_set():
            data = self.device.read(timeout_s=self.config.cycle_s)
            now = self._now()
            self.loop_gaps.note(now)
            with self._lock:
                if data:
                    self.stats.bytes_rx += len(data)
                    for frame in self._reader.feed(data):
                        self._handle(frame, now)
                self._step(now - last, now)
            last = now
            if not data:
                # read() returns at once while the port is closed; keep the cycle period
                remaining = self.config.cycle_s - (self._now() - now)
                if remaining > 0 and not self.device.is_open:
                    self._stop.wait(remaining)

    def _step(self, dt: float, now: float) -> None:
        if self.stats.joystick_override:
            forward, turn = self._joystick
            self._axes[0].target = forward * self.config.joystick_full_speed_mps
            self._axes[1].target = turn * self.config.joystick_full_turn_radps
        elif now - self._last_move_s > self.config.command_timeout_s \
                and not self._failsafe_tripped:
            self._failsafe_tripped = True
            self.stats.failsafe_stops += 1
            for axis in self._axes:
                axis.target = 0.0
        coast = (self.config.coast_decel_mps2, self.config.coast_decel_radps2)
        for axis, coast_decel in zip(self._axes, coast):
            if self.stats.brake_on:
                axis.target = 0.0
                if self.config.brake_stops_motion:
                    axis.applied = 0.0
                    continue
                rate = coast_decel   # drive disabled: the base rolls out
            else:
                rate = axis.accel
            limit = rate * max(0.0, dt)
            axis.applied += max(-limit, min(limit, axis.target - axis.applied))
        trans, rot = self._axes
        self.plant.drive(trans.applied, rot.applied)
        self.stats.applied_v_mps, self.stats.applied_w_radps = trans.applied, rot.applied
        self.stats.target_v_mps, self.stats.target_w_radps = trans.target, rot.target
        if self._report_period_s > 0 and now >= self._next_report_s:
            self._next_report_s = max(self._next_report_s + self._report_period_s, now)
            self._send_reports()
        bumpers = self._bumpers()
        changed = bumpers != self.stats.bumpers
        self.stats.bumpers = bumpers
        if self._dio_period_s > 0 and changed:
            self.stats.dio_updates += 1
            self._reply(_Op.DIO, _Op.DIO_UPDATE,
                        struct.pack('>IBH', self._timestamp_ms(), _BUMPER_ADDRESS, bumpers))
        if self._dio_period_s > 0 and now >= self._next_dio_s:
            self._next_dio_s = max(self._next_dio_s + self._dio_period_s, now)
            self._reply(_Op.DIO, _Op.DIO_REPORT,
                        struct.pack('>IBH', self._timestamp_ms(), _BUMPER_ADDRESS, bumpers))

    def _bumpers(self) -> int:
        return self.plant.bumpers() | self._forced_bumpers

    def _reply(self, port: int, opcode: int, data: bytes) -> bool:
        if self._drop_replies:
            self.stats.replies_dropped += 1
            return False
        self._seq = (self._seq + 1) & 0xFF
        return self.device.write(_frame(port, self._seq, opcode, data,
                                        self.config.stuff_replies))

    def _send_reports(self) -> None:
        distance_m, bearing_rad = self.plant.wheel_odometry()
        cfg = self.config
        ts = self._timestamp_ms()
        for axis, position, units in ((0, distance_m, cfg.distance_units_per_m),
                                      (1, bearing_rad, cfg.angle_units_per_rad)):
            if not self._report_mask & (1 << axis):
                continue
            state = self._axes[axis]
            raw_pos = _i32(round(position * units))
            data = struct.pack('>IIBiiii', 0, ts, axis, raw_pos,
                               _i32(round(state.applied * units)),
                               _i32(round(state.accel * units)), _i32(state.torque))
            if self._reply(_Op.MOT, _Op.MOT_SYSTEM_REPORT, data):
                self.stats.reports_tx += 1

    def _handle(self, frame: tuple[int, int, int, bytes], now: float) -> None:
        port, _seq, opcode, data = frame
        key = (port, opcode)
        if key == (_Op.MOT, _Op.MOT_AXIS_SET_DIR) and len(data) == 14:
            axis, speed, accel, torque, direction = struct.unpack('>BIIIB', data)
            if axis not in (0, 1):
                self.stats.unknown_packets += 1
                return
            if self.stats.joystick_override:
                self.stats.axis_commands_ignored += 1
                return
            units = (self.config.distance_units_per_m, self.config.angle_units_per_rad)[axis]
            sign = 1.0 if direction else -1.0
            state = self._axes[axis]
            state.target = sign * speed / units
            if accel:
                state.accel = accel / units
            state.torque = torque
            self._last_move_s = now
            self._failsafe_tripped = False
            self.stats.axis_commands += 1
            if speed <= 1:
                self.stats.zero_commands += 1
            if axis == 1 and self.on_command is not None:
                self.on_command(now, self._axes[0].target, self._axes[1].target)
        elif key == (_Op.MOT, _Op.MOT_SYSTEM_REPORT_REQ) and len(data) == 8:
            period_us, mask = struct.unpack('>II', data)
            self._report_period_s = period_us / 1e6 if mask else 0.0
            self._report_mask = mask if period_us else 0
            self._next_report_s = now
            self.stats.report_period_us, self.stats.report_mask = period_us, self._report_mask
        elif key == (_Op.DIO, _Op.DIO_REPORTS_REQ) and len(data) == 4:
            (period_us,) = struct.unpack('>I', data)
            self._dio_period_s = period_us / 1e6
            self._next_dio_s = now
        elif key == (_Op.SYS, _Op.SYS_STATUS) and not data:
            volts_raw = max(0, round((self.config.battery_volts - 1.2) * 100))
            if self._reply(_Op.SYS, _Op.SYS_STATUS,
                           struct.pack('>IIB', self._timestamp_ms(), volts_raw,
                                       int(self.stats.brake_on))):
                self.stats.status_replies += 1
        elif key == (_Op.JSTK, _Op.JSTK_GET_STATE) and not data:
            forward, turn = self._joystick
            self.stats.joystick_polls += 1
            self._reply(_Op.JSTK, _Op.JSTK_GET_STATE, struct.pack(
                '>IiiB', self._timestamp_ms(), round(turn * 1000), round(forward * 1000),
                int(self.stats.joystick_override)))
        elif key == (_Op.MOT, _Op.MOT_BRAKE_SET) and not data:
            self.stats.brake_on = True
        elif key == (_Op.MOT, _Op.MOT_BRAKE_RELEASE) and not data:
            self.stats.brake_on = False
        elif key == (_Op.MOT, _Op.MOT_SET_DEFAULTS) and not data:
            self._axes[0].accel = self.config.default_accel_mps2
            self._axes[1].accel = self.config.default_accel_radps2
        elif key == (_Op.SONAR, _Op.SONAR_RUN):
            pass  # no sonar ring on this model
        else:
            self.stats.unknown_packets += 1

    def snapshot(self) -> dict[str, object]:
        with self._lock:
            return self.stats.as_dict()


def _i32(value: int) -> int:
    value = int(value) & 0xFFFFFFFF
    return value - (1 << 32) if value & 0x80000000 else value
