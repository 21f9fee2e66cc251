"""StandardFirmata (protocol 2.x) messages: bytes <-> typed messages, no I/O, no clocks.

Command bytes have the top bit set, data bytes are 7-bit. The host uses: set pin mode (0xF4),
digital port write (0x90 | port, 7+1 bits), set digital pin value (0xF5), report digital port
(0xD0 | port), protocol version (0xF9), the firmware query (sysex 0x79) and the pin-state query
(sysex 0x6D). The board reports digital ports on change (0x90 | port), analog values
(0xE0 | pin), versions and sysex replies (the pin-state reply 0x6E: pin, mode, level).

`FirmataDecoder` is an incremental parser: it never raises, drops bytes that do not fit a
message (counted in `discarded_bytes`) and resynchronises on the next command byte.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

DIGITAL_MESSAGE = 0x90
ANALOG_MESSAGE = 0xE0
REPORT_ANALOG = 0xC0
REPORT_DIGITAL = 0xD0
START_SYSEX = 0xF0
SET_PIN_MODE = 0xF4
SET_DIGITAL_PIN_VALUE = 0xF5
END_SYSEX = 0xF7
PROTOCOL_VERSION = 0xF9
SYSTEM_RESET = 0xFF
REPORT_FIRMWARE = 0x79
PIN_STATE_QUERY = 0x6D
PIN_STATE_RESPONSE = 0x6E
STRING_DATA = 0x71
MAX_SYSEX_BYTES = 256


class FirmataError(Exception):
    """Base of the Firmata link's failures."""


class FirmataProtocolError(FirmataError):
    """Bytes that are not one well-formed Firmata message."""


class PinMode(enum.IntEnum):
    INPUT = 0x00
    OUTPUT = 0x01
    ANALOG = 0x02
    PWM = 0x03
    SERVO = 0x04
    PULLUP = 0x0B


@dataclass(frozen=True)
class DigitalPortReport:
    """8 pins of one port (bit i = pin 8 * port + i)."""

    port: int
    mask: int

    def pin(self, pin: int) -> bool:
        return bool(self.mask >> (pin - 8 * self.port) & 1)


@dataclass(frozen=True)
class AnalogReport:
    pin: int
    value: int


@dataclass(frozen=True)
class ProtocolVersion:
    major: int
    minor: int


@dataclass(frozen=True)
class FirmwareReport:
    major: int
    minor: int
    name: str


@dataclass(frozen=True)
class PinStateReport:
    """The board's answer to a pin-state query: the pin's mode as it stands and its level."""

    pin: int
    mode: int
    state: int


@dataclass(frozen=True)
class StringData:
    text: str


@dataclass(frozen=True)
class Sysex:
    """Any other sysex reply (capability, pin state, ...), payload as 7-bit bytes."""

    command: int
    data: bytes


FirmataMessage = (DigitalPortReport | AnalogReport | ProtocolVersion | FirmwareReport
                  | PinStateReport | StringData | Sysex)


# ---- encoders (host -> board) ----------------------------------------------------------------


def _check_pin(pin: int) -> None:
    if not 0 <= pin <= 127:
        raise ValueError(f'pin {pin} outside 0..127')


def encode_set_pin_mode(pin: int, mode: PinMode) -> bytes:
    _check_pin(pin)
    return bytes([SET_PIN_MODE, pin, PinMode(mode)])


def encode_digital_port(port: int, mask: int) -> bytes:
    if not 0 <= port <= 15 or not 0 <= mask <= 0xFF:
        raise ValueError(f'port {port} / mask {mask} out of range')
    return bytes([DIGITAL_MESSAGE | port, mask & 0x7F, (mask >> 7) & 0x01])


def encode_set_digital_pin(pin: int, value: bool) -> bytes:
    _check_pin(pin)
    return bytes([SET_DIGITAL_PIN_VALUE, pin, 1 if value else 0])


def encode_report_digital(port: int, enable: bool) -> bytes:
    if not 0 <= port <= 15:
        raise ValueError(f'port {port} outside 0..15')
    return bytes([REPORT_DIGITAL | port, 1 if enable else 0])


def encode_query_version() -> bytes:
    return bytes([PROTOCOL_VERSION])


def encode_query_firmware() -> bytes:
    return bytes([START_SYSEX, REPORT_FIRMWARE, END_SYSEX])


def encode_query_pin_state(pin: int) -> bytes:
    _check_pin(pin)
    return bytes([START_SYSEX, PIN_STATE_QUERY, pin, END_SYSEX])


def decode_two_byte_string(data: bytes) -> str:
    """Sysex text: each character as LSB (7 bits) then MSB."""
    chars = [(data[i] & 0x7F) | ((data[i + 1] & 0x7F) << 7) for i in range(0, len(data) - 1, 2)]
    return ''.join(chr(c) for c in chars)


def _decode_sysex(body: bytes) -> FirmataMessage:
    if not body:
        raise FirmataProtocolError('empty sysex')
    command, data = body[0], body[1:]
    if command == REPORT_FIRMWARE:
        if len(data) < 2:
            raise FirmataProtocolError('firmware report without version')
        return FirmwareReport(data[0], data[1], decode_two_byte_string(data[2:]))
    if command == PIN_STATE_RESPONSE:
        if len(data) < 2:
            raise FirmataProtocolError('pin state reply without pin and mode')
        state = 0
        for i, b in enumerate(data[2:6]):
            state |= (b & 0x7F) << (7 * i)
        return PinStateReport(data[0], data[1], state)
    if command == STRING_DATA:
        return StringData(decode_two_byte_string(data))
    return Sysex(command, bytes(data))


def decode_message(data: bytes) -> FirmataMessage:
    """Decode exactly one complete message (the fuzzed reference for `FirmataDecoder`)."""
    decoder = FirmataDecoder()
    messages = decoder.feed(data)
    if len(messages) != 1 or decoder.discarded_bytes or decoder.partial:
        raise FirmataProtocolError(f'{data.hex()} is not exactly one Firmata message')
    return messages[0]


def _data_length(command: int) -> int | None:
    """Data bytes that follow a (non-sysex) command byte; None for an unknown command."""
    high = command & 0xF0
    if high in (DIGITAL_MESSAGE, ANALOG_MESSAGE):
        return 2
    if high in (REPORT_ANALOG, REPORT_DIGITAL):
        return 1
    if command in (PROTOCOL_VERSION, SET_PIN_MODE, SET_DIGITAL_PIN_VALUE):
        return 2
    if command == SYSTEM_RESET:
        return 0
    return None


class FirmataDecoder:
    """Incremental board -> host parser; never raises, never loses sync for good."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._in_sysex = False
        self.discarded_bytes = 0
        self.messages = 0
        self.bad_messages = 0

    @property
    def partial(self) -> bool:
        return bool(self._buf)

    def feed(self, data: bytes) -> list[FirmataMessage]:
        out: list[FirmataMessage] = []
        for b in bytes(data):
            msg = self._byte(b)
            if msg is not None:
                out.append(msg)
                self.messages += 1
        return out

    def _byte(self, b: int) -> FirmataMessage | None:
        if self._in_sysex:
            if b == END_SYSEX:
                body = bytes(self._buf[1:])
                self._buf.clear()
                self._in_sysex = False
                try:
                    return _decode_sysex(body)
                except FirmataProtocolError:
                    self.bad_messages += 1
                    self.discarded_bytes += len(body) + 2
                    return None
            if b & 0x80 or len(self._buf) > MAX_SYSEX_BYTES:
                # a command byte inside sysex: the sysex was cut off; start over at this byte
                self.discarded_bytes += len(self._buf)
                self._buf.clear()
                self._in_sysex = False
                if not b & 0x80:
                    self.discarded_bytes += 1
                    return None
                return self._byte(b)
            self._buf.append(b)
            return None
        if b & 0x80:
            if self._buf:  # an incomplete message interrupted by a new command
                self.discarded_bytes += len(self._buf)
                self._buf.clear()
            if b == START_SYSEX:
                self._in_sysex = True
                self._buf.append(b)
                return None
            if _data_length(b) is None:
                self.discarded_bytes += 1
                return None
            self._buf.append(b)
        else:
            if not self._buf:
                self.discarded_bytes += 1
                return None
            self._buf.append(b)
        command = self._buf[0]
        need = _data_length(command)
        if need is None or len(self._buf) - 1 < need:
            return None
        body = bytes(self._buf[1:])
        self._buf.clear()
        high = command & 0xF0
        if high == DIGITAL_MESSAGE:
            return DigitalPortReport(command & 0x0F, (body[0] & 0x7F) | ((body[1] & 0x01) << 7))
        if high == ANALOG_MESSAGE:
            return AnalogReport(command & 0x0F, body[0] | (body[1] << 7))
        if command == PROTOCOL_VERSION:
            return ProtocolVersion(body[0], body[1])
        # Host -> board commands echoed back are not board messages: count and drop them.
        self.bad_messages += 1
        self.discarded_bytes += 1 + len(body)
        return None
