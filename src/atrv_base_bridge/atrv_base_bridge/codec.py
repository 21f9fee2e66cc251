"""rFLEX packets: pure functions over bytes and frozen dataclasses (no I/O, no clocks).

Wire format (docs/hardware-protocols.md): ESC STX, port, id, opcode, len, data,
checksum (XOR of port..data), ESC ETX; big-endian fields; inside the frame 0x1B is stuffed as
1B 00 and 0x7C as 7C 1B 01. `StreamDecoder` turns an arbitrary byte stream into packets and
always resynchronises on the next ESC STX, so garbage can cost packets but never sync for good.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

ESC, STX, ETX = 0x1B, 0x02, 0x03
_STUFF_ESC, _STUFF_DROP = 0x00, 0x01
BAR = 0x7C

# ports
SYS, MOT, JSTK, SONAR, DIO, IR = 1, 2, 3, 4, 5, 6

# opcodes (per port)
SYS_STATUS = 1
MOT_AXIS_SET_DIR = 7
MOT_SET_DEFAULTS = 10
MOT_BRAKE_SET = 11
MOT_BRAKE_RELEASE = 12
MOT_SYSTEM_REPORT = 33
MOT_SYSTEM_REPORT_REQ = 34
JSTK_GET_STATE = 0
SONAR_RUN = 0
SONAR_REPORT = 2
DIO_REPORTS_REQ = 0
DIO_REPORT = 1
DIO_UPDATE = 3

AXIS_TRANSLATION, AXIS_ROTATION = 0, 1
MAX_DATA_LEN = 255
U32_MAX = 0xFFFFFFFF


class RflexError(Exception):
    """Base of every error this package raises about the rFLEX protocol or link."""


class RflexProtocolError(RflexError):
    """Bytes that are not a well-formed rFLEX packet."""


class RflexFramingError(RflexProtocolError):
    """Missing start/end marker, bad escape sequence, or a length that does not match."""


class RflexChecksumError(RflexProtocolError):
    """The XOR checksum does not match the packet contents."""


class RflexPayloadError(RflexProtocolError):
    """A well-framed packet whose data does not fit its opcode (wrong length)."""


class RflexLinkError(RflexError):
    """The serial port could not be opened or used."""


@dataclass(frozen=True)
class Packet:
    """One unstuffed rFLEX packet."""

    port: int
    opcode: int
    data: bytes = b''
    seq_id: int = 0

    def __post_init__(self) -> None:
        for name in ('port', 'opcode', 'seq_id'):
            if not 0 <= getattr(self, name) <= 0xFF:
                raise RflexPayloadError(f'{name} {getattr(self, name)} does not fit a byte')
        if len(self.data) > MAX_DATA_LEN:
            raise RflexPayloadError(f'data of {len(self.data)} bytes exceeds {MAX_DATA_LEN}')


def checksum(body: bytes) -> int:
    """XOR of port, id, opcode, len and data (the unstuffed bytes)."""
    value = 0
    for byte in body:
        value ^= byte
    return value


def _body(packet: Packet) -> bytes:
    return bytes((packet.port, packet.seq_id, packet.opcode, len(packet.data))) + packet.data


def stuff(raw: bytes) -> bytes:
    out = bytearray()
    for byte in raw:
        if byte == ESC:
            out += b'\x1b\x00'
        elif byte == BAR:
            out += b'\x7c\x1b\x01'
        else:
            out.append(byte)
    return bytes(out)


def encode_packet(packet: Packet, *, stuffing: bool = True) -> bytes:
    """The packet's wire bytes. Without `stuffing` the caller must avoid 0x1B in the body."""
    body = _body(packet)
    inner = body + bytes((checksum(body),))
    if stuffing:
        inner = stuff(inner)
    elif ESC in inner:
        raise RflexPayloadError('unstuffed packet contains 0x1B; enable stuffing or avoid it')
    return bytes((ESC, STX)) + inner + bytes((ESC, ETX))


def needs_stuffing(packet: Packet) -> bool:
    """True if the unstuffed body or checksum holds an ESC byte (the receiver would misframe)."""
    body = _body(packet)
    return ESC in body or checksum(body) == ESC


def _parse_inner(inner: bytes) -> Packet:
    if len(inner) < 5:
        raise RflexFramingError(f'packet of {len(inner)} bytes is shorter than a header')
    port, seq_id, opcode, length = inner[0], inner[1], inner[2], inner[3]
    if len(inner) != 5 + length:
        raise RflexFramingError(f'length field says {length} data bytes, '
                                f'frame holds {len(inner) - 5}')
    body, received = inner[:-1], inner[-1]
    expected = checksum(body)
    if received != expected:
        raise RflexChecksumError(f'checksum 0x{received:02x}, expected 0x{expected:02x}')
    return Packet(port=port, opcode=opcode, data=bytes(inner[4:-1]), seq_id=seq_id)


def decode_packet(frame: bytes) -> Packet:
    """Decode exactly one stuffed frame (ESC STX ... ESC ETX); raises RflexProtocolError."""
    if len(frame) < 4 or frame[0] != ESC or frame[1] != STX:
        raise RflexFramingError('frame does not start with ESC STX')
    if frame[-2] != ESC or frame[-1] != ETX:
        raise RflexFramingError('frame does not end with ESC ETX')
    inner = bytearray()
    i, end = 2, len(frame) - 2
    while i < end:
        byte = frame[i]
        if byte != ESC:
            inner.append(byte)
            i += 1
            continue
        nxt = frame[i + 1] if i + 1 < end else None
        if nxt == _STUFF_ESC:
            inner.append(ESC)
        elif nxt == _STUFF_DROP:
            pass
        else:
            raise RflexFramingError(f'bad escape 1b {nxt if nxt is None else hex(nxt)} '
                                    f'at offset {i}')
        i += 2
    return _parse_inner(bytes(inner))


@dataclass
class DecoderStats:
    packets_rx: int = 0
    checksum_errors: int = 0
    framing_errors: int = 0
    bytes_discarded: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class StreamDecoder:
    """Incremental decoder: feed any bytes, get whole packets; errors are counted, not raised.

    State is the frame being collected (None while hunting for ESC STX) and whether the last
    byte was an ESC. ESC STX always starts a new frame, even inside one, so a valid packet after
    any garbage (including a dangling ESC) is never lost.
    """

    max_frame: int = 2 * (MAX_DATA_LEN + 5) + 8
    stats: DecoderStats = field(default_factory=DecoderStats)
    _frame: bytearray | None = None
    _escaped: bool = False
    errors: list[RflexProtocolError] = field(default_factory=list)
    keep_errors: int = 16

    def _error(self, exc: RflexProtocolError) -> None:
        if isinstance(exc, RflexChecksumError):
            self.stats.checksum_errors += 1
        else:
            self.stats.framing_errors += 1
        self.errors.append(exc)
        del self.errors[:-self.keep_errors]

    def _abandon(self, reason: str) -> None:
        if self._frame is not None:
            self.stats.bytes_discarded += len(self._frame)
            self._error(RflexFramingError(reason))
        self._frame = None

    def feed(self, data: bytes) -> list[Packet]:
        out: list[Packet] = []
        for byte in data:
            if self._escaped:
                self._escaped = False
                if byte == STX:
                    self._abandon('ESC STX inside a packet')
                    self._frame = bytearray()
                elif self._frame is None:
                    self.stats.bytes_discarded += 1
                    if byte == ESC:
                        self._escaped = True
                elif byte == _STUFF_ESC:
                    self._frame.append(ESC)
                elif byte == _STUFF_DROP:
                    pass
                elif byte == ETX:
                    frame, self._frame = bytes(self._frame), None
                    try:
                        out.append(_parse_inner(frame))
                        self.stats.packets_rx += 1
                    except RflexProtocolError as exc:
                        self.stats.bytes_discarded += len(frame)
                        self._error(exc)
                else:
                    self._abandon(f'bad escape 1b {byte:02x}')
                    if byte == ESC:  # the second ESC may start the next packet
                        self._escaped = True
                    else:
                        self.stats.bytes_discarded += 1
            elif byte == ESC:
                self._escaped = True
            elif self._frame is None:
                self.stats.bytes_discarded += 1
            else:
                self._frame.append(byte)
                if len(self._frame) > self.max_frame:
                    self._abandon('packet longer than any valid one')
        return out


# ---- typed messages -----------------------------------------------------------------------

@dataclass(frozen=True)
class AxisCommand:
    """MOT_AXIS_SET_DIR: one axis' set point in raw units (magnitude + direction bit)."""

    axis: int
    speed_raw: int
    accel_raw: int
    torque_raw: int
    forward: bool


@dataclass(frozen=True)
class ReportRequest:
    """MOT_SYSTEM_REPORT_REQ: report period in microseconds and axis mask (0/0 = off)."""

    period_us: int
    mask: int


@dataclass(frozen=True)
class MotorReport:
    """MOT_SYSTEM_REPORT for one axis (raw units)."""

    rv: int
    timestamp: int
    axis: int
    position: int
    velocity: int
    accel: int
    torque: int


@dataclass(frozen=True)
class SysStatus:
    """SYS_STATUS reply: controller timestamp, raw battery voltage and brake state."""

    timestamp: int
    volts_raw: int
    brake_on: bool


@dataclass(frozen=True)
class DioReport:
    """DIO_REPORT / DIO_UPDATE: one digital I/O address (bumpers from 0x40)."""

    timestamp: int
    address: int
    state: int
    update: bool = False


@dataclass(frozen=True)
class JoystickState:
    timestamp: int
    x: int
    y: int
    buttons: int


@dataclass(frozen=True)
class DioReportRequest:
    period_us: int


@dataclass(frozen=True)
class SimpleCommand:
    """A data-less host command: SYS_STATUS poll, MOT_SET_DEFAULTS, brake set/release."""

    port: int
    opcode: int


_AXIS = struct.Struct('>BIIIB')
_REPORT_REQ = struct.Struct('>II')
_MOTOR_REPORT = struct.Struct('>IIBiiii')
_SYS_STATUS = struct.Struct('>IIB')
_DIO = struct.Struct('>IBH')
_JSTK = struct.Struct('>IiiB')
_SONAR_RUN = struct.Struct('>IIIB')
_U32 = struct.Struct('>I')


def _u32(name: str, value: int) -> int:
    if not 0 <= value <= U32_MAX:
        raise RflexPayloadError(f'{name} {value} does not fit an unsigned 32-bit field')
    return value


def axis_set_dir(cmd: AxisCommand) -> Packet:
    data = _AXIS.pack(cmd.axis, _u32('speed', cmd.speed_raw), _u32('accel', cmd.accel_raw),
                      _u32('torque', cmd.torque_raw), 1 if cmd.forward else 0)
    return Packet(MOT, MOT_AXIS_SET_DIR, data)


def report_request(period_us: int, mask: int) -> Packet:
    return Packet(MOT, MOT_SYSTEM_REPORT_REQ,
                  _REPORT_REQ.pack(_u32('period', period_us), _u32('mask', mask)))


def dio_reports_request(period_us: int) -> Packet:
    return Packet(DIO, DIO_REPORTS_REQ, _U32.pack(_u32('period', period_us)))


def sonar_run(on: bool, echo_delay_us: int = 30000, ping_delay_us: int = 0,
              set_delay_us: int = 0) -> Packet:
    data = _SONAR_RUN.pack(echo_delay_us, ping_delay_us, set_delay_us, 2 if on else 0)
    return Packet(SONAR, SONAR_RUN, data, seq_id=4)


def sys_status_poll() -> Packet:
    return Packet(SYS, SYS_STATUS)


def joystick_poll() -> Packet:
    return Packet(JSTK, JSTK_GET_STATE)


def set_defaults() -> Packet:
    return Packet(MOT, MOT_SET_DEFAULTS)


def brake(on: bool) -> Packet:
    return Packet(MOT, MOT_BRAKE_SET if on else MOT_BRAKE_RELEASE)


def motor_report(report: MotorReport, seq_id: int = 0) -> Packet:
    data = _MOTOR_REPORT.pack(report.rv, report.timestamp, report.axis, report.position,
                              report.velocity, report.accel, report.torque)
    return Packet(MOT, MOT_SYSTEM_REPORT, data, seq_id)


def sys_status_reply(status: SysStatus, seq_id: int = 0) -> Packet:
    return Packet(SYS, SYS_STATUS,
                  _SYS_STATUS.pack(status.timestamp, status.volts_raw, int(status.brake_on)),
                  seq_id)


def dio_report(report: DioReport, seq_id: int = 0) -> Packet:
    return Packet(DIO, DIO_UPDATE if report.update else DIO_REPORT,
                  _DIO.pack(report.timestamp, report.address, report.state), seq_id)


Message = (AxisCommand | ReportRequest | MotorReport | SysStatus | DioReport | JoystickState
           | DioReportRequest | SimpleCommand)


def _unpack(fmt: struct.Struct, packet: Packet, what: str) -> tuple:
    if len(packet.data) != fmt.size:
        raise RflexPayloadError(f'{what}: {len(packet.data)} data bytes, expected {fmt.size}')
    return fmt.unpack(packet.data)


def parse_from_base(packet: Packet) -> Message | None:
    """Typed view of a packet the controller sent; None for ports/opcodes we do not use."""
    key = (packet.port, packet.opcode)
    if key == (MOT, MOT_SYSTEM_REPORT):
        return MotorReport(*_unpack(_MOTOR_REPORT, packet, 'MOT_SYSTEM_REPORT'))
    if key == (SYS, SYS_STATUS):
        ts, volts, brake_on = _unpack(_SYS_STATUS, packet, 'SYS_STATUS')
        return SysStatus(ts, volts, bool(brake_on))
    if key in ((DIO, DIO_REPORT), (DIO, DIO_UPDATE)):
        ts, address, state = _unpack(_DIO, packet, 'DIO_REPORT')
        return DioReport(ts, address, state, update=packet.opcode == DIO_UPDATE)
    if key == (JSTK, JSTK_GET_STATE):
        return JoystickState(*_unpack(_JSTK, packet, 'JSTK_GET_STATE'))
    return None


def parse_from_host(packet: Packet) -> Message | None:
    """Typed view of a packet the host sent (what a controller, or our emulator, receives)."""
    key = (packet.port, packet.opcode)
    if key == (MOT, MOT_AXIS_SET_DIR):
        axis, speed, accel, torque, direction = _unpack(_AXIS, packet, 'MOT_AXIS_SET_DIR')
        return AxisCommand(axis, speed, accel, torque, bool(direction))
    if key == (MOT, MOT_SYSTEM_REPORT_REQ):
        return ReportRequest(*_unpack(_REPORT_REQ, packet, 'MOT_SYSTEM_REPORT_REQ'))
    if key == (DIO, DIO_REPORTS_REQ):
        return DioReportRequest(*_unpack(_U32, packet, 'DIO_REPORTS_REQ'))
    if key in ((SYS, SYS_STATUS), (MOT, MOT_SET_DEFAULTS), (MOT, MOT_BRAKE_SET),
               (MOT, MOT_BRAKE_RELEASE), (JSTK, JSTK_GET_STATE)):
        if packet.data:
            raise RflexPayloadError(f'port {packet.port} opcode {packet.opcode} takes no data')
        return SimpleCommand(packet.port, packet.opcode)
    return None


def _without_esc(value: int) -> int:
    """`value` with each 0x1B byte (low to high) bumped to 0x1C; never carries."""
    for shift in range(0, 32, 8):
        if (value >> shift) & 0xFF == ESC:
            value += 1 << shift
    return value


def avoid_escape_bytes(cmd: AxisCommand) -> AxisCommand:
    """The closest set point whose unstuffed packet holds no 0x1B (stuffing-off fallback).

    Existing drivers never stuff and dodge the "hardware bug" by never sending 0x1B; we raise each
    field just past any 0x1B byte (a low byte costs 1 raw unit, ~7 um/s) and then the torque
    until the checksum is clean too.
    """
    fixed = AxisCommand(cmd.axis, _without_esc(cmd.speed_raw), _without_esc(cmd.accel_raw),
                        _without_esc(cmd.torque_raw), cmd.forward)
    for step in range(8):
        torque = _without_esc(fixed.torque_raw + step) if step else fixed.torque_raw
        candidate = AxisCommand(fixed.axis, fixed.speed_raw, fixed.accel_raw, torque,
                                fixed.forward)
        if torque <= U32_MAX and not needs_stuffing(axis_set_dir(candidate)):
            return candidate
    raise RflexPayloadError('cannot avoid 0x1B in the checksum')
