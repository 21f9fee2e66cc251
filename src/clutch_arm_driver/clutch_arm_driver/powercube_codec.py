"""SCHUNK PowerCube ("M5") CAN protocol: frames <-> typed messages, no I/O, no clocks.

Frames are (arbitration_id, data) pairs so the codec does not depend on python-can; the bus
turns them into `can.Message`s. Facts: docs/hardware-protocols.md.
Every GET/PUT to one module is answered by exactly one ACK on 0x0A0 + id whose bytes 0 and 1
echo the command and the parameter or motion mode; `Ack.key` is what the bus matches on.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

GET_BASE_ID = 0x0C0
PUT_BASE_ID = 0x0E0
ACK_BASE_ID = 0x0A0
BROADCAST_ID = 0x100
MIN_MODULE_ID = 1
MAX_MODULE_ID = 31
ACK_OK = 0x64


class PowerCubeError(Exception):
    """Base of every PowerCube failure the driver reports."""


class PowerCubeProtocolError(PowerCubeError):
    """A frame that does not decode as the protocol says."""


class PowerCubeTimeout(PowerCubeError):
    """A module did not answer within the reply timeout (after the retries)."""


class PowerCubeDeviceStateError(PowerCubeError):
    """A module answered but its state refuses what was asked (ERROR, HALTED, not homed)."""


class Command(enum.IntEnum):
    RESET = 0x00
    HOME = 0x01
    HALT = 0x02
    WATCHDOG = 0x07  # broadcast only
    SET_EXTENDED = 0x08
    RECALC_PID = 0x09  # SET_BAUD when broadcast
    GET_EXTENDED = 0x0A
    SET_MOTION = 0x0B
    START_MOVE = 0x0F  # broadcast only


class MotionMode(enum.IntEnum):
    FRAMP = 0x04
    FSTEP = 0x06
    FVEL = 0x07
    FCUR = 0x08
    IRAMP = 0x09
    ISTEP = 0x0B
    IVEL = 0x0C
    ICUR = 0x0D
    # Same commands, answered with the extended ACK (position + short state + DIO).
    FRAMP_ACK = 0x0E
    FSTEP_ACK = 0x10
    FVEL_ACK = 0x11
    FCUR_ACK = 0x12
    IRAMP_ACK = 0x13
    ISTEP_ACK = 0x15
    IVEL_ACK = 0x16
    ICUR_ACK = 0x17


EXTENDED_ACK_MODES = frozenset({
    MotionMode.FRAMP_ACK, MotionMode.FSTEP_ACK, MotionMode.FVEL_ACK, MotionMode.FCUR_ACK,
    MotionMode.IRAMP_ACK, MotionMode.ISTEP_ACK, MotionMode.IVEL_ACK, MotionMode.ICUR_ACK})
_FLOAT_MODES = frozenset({MotionMode.FRAMP, MotionMode.FVEL, MotionMode.FCUR,
                          MotionMode.FRAMP_ACK, MotionMode.FVEL_ACK, MotionMode.FCUR_ACK})
_TIMED_MODES = frozenset({MotionMode.FSTEP, MotionMode.FSTEP_ACK,
                          MotionMode.ISTEP, MotionMode.ISTEP_ACK})
_INT_MODES = frozenset({MotionMode.IRAMP, MotionMode.IVEL, MotionMode.IRAMP_ACK,
                        MotionMode.IVEL_ACK})
_SHORT_MODES = frozenset({MotionMode.ICUR, MotionMode.ICUR_ACK})


class Param(enum.IntEnum):
    DEF_GEAR_RATIO = 0x01
    DEF_MIN_POS = 0x03
    DEF_MAX_POS = 0x04
    DEF_MAX_VEL = 0x0A
    DEF_MAX_ACC = 0x0C
    DEF_MAX_CUR = 0x0E
    DEF_SERIAL_NO = 0x1A
    DEF_CONFIG = 0x1B
    DEF_INC_PER_TURN = 0x1C
    DEF_VERSION = 0x1D
    DEF_ADDRESS = 0x20
    CUBE_STATE = 0x27
    CONFIG = 0x39
    ACT_POS = 0x3C
    DELTA_POS = 0x3F
    ACT_VEL = 0x41
    MIN_POS = 0x45
    MAX_POS = 0x46
    MAX_VEL = 0x48
    MAX_ACC = 0x4A
    MAX_CUR = 0x4C
    CUR = 0x4D
    TARGET_VEL = 0x4F
    TARGET_ACC = 0x50
    POS_STATE_DIO = 0x62
    TEMPERATURE = 0x72


# struct formats of the value in bytes 2.. ('<f' float, '<I' u32, '<H' u16, '<B' u8).
PARAM_FORMATS: dict[int, str] = {
    Param.DEF_GEAR_RATIO: '<f', Param.DEF_MIN_POS: '<f', Param.DEF_MAX_POS: '<f',
    Param.DEF_MAX_VEL: '<f', Param.DEF_MAX_ACC: '<f', Param.DEF_MAX_CUR: '<f',
    Param.DEF_SERIAL_NO: '<I', Param.DEF_CONFIG: '<I', Param.DEF_INC_PER_TURN: '<I',
    Param.DEF_VERSION: '<H', Param.DEF_ADDRESS: '<B', Param.CUBE_STATE: '<I',
    Param.CONFIG: '<I', Param.ACT_POS: '<f', Param.DELTA_POS: '<f', Param.ACT_VEL: '<f',
    Param.MIN_POS: '<f', Param.MAX_POS: '<f', Param.MAX_VEL: '<f', Param.MAX_ACC: '<f',
    Param.MAX_CUR: '<f', Param.CUR: '<f', Param.TARGET_VEL: '<f', Param.TARGET_ACC: '<f',
    Param.POS_STATE_DIO: '<fBB', Param.TEMPERATURE: '<f',
}


class StateFlag(enum.IntFlag):
    """Bits of the CubeState word (parameter 0x27)."""

    ERROR = 0x1
    HOME_OK = 0x2
    HALTED = 0x4
    POWERFAULT = 0x8
    TOW_ERROR = 0x10
    COMM_ERROR = 0x20
    SWR = 0x40
    SW1 = 0x80
    SW2 = 0x100
    BRAKEACTIVE = 0x200
    CURLIMIT = 0x400
    MOTION = 0x800
    RAMP_ACC = 0x1000
    RAMP_STEADY = 0x2000
    RAMP_DEC = 0x4000
    RAMP_END = 0x8000
    INPROGRESS = 0x10000
    FULLBUFFER = 0x20000
    POW_VOLT_ERR = 0x40000
    POW_FET_TEMP = 0x80000
    POW_WDG_TEMP = 0x100000
    POW_SHORTCUR = 0x200000
    POW_HALLERR = 0x400000
    POW_INTEGRALERR = 0x800000
    CPU_OVERLOAD = 0x1000000
    BEYOND_HARD = 0x2000000
    BEYOND_SOFT = 0x4000000


FAULT_FLAGS = (StateFlag.ERROR | StateFlag.POWERFAULT | StateFlag.TOW_ERROR
               | StateFlag.POW_VOLT_ERR | StateFlag.POW_FET_TEMP | StateFlag.POW_WDG_TEMP
               | StateFlag.POW_SHORTCUR | StateFlag.POW_HALLERR | StateFlag.POW_INTEGRALERR
               | StateFlag.BEYOND_HARD)


_ALL_STATE_BITS = sum(f.value for f in StateFlag)
_MODE_VALUES = frozenset(m.value for m in MotionMode)


class ShortState(enum.IntFlag):
    """Byte 6 of an extended motion ACK and of PosStateDio."""

    NOT_READY = 0x1
    SWR = 0x2
    SW1 = 0x4
    SW2 = 0x8
    MOTION = 0x10
    RAMP_END = 0x20
    INPROGRESS = 0x40
    FULLBUFFER = 0x80


@dataclass(frozen=True)
class Frame:
    """One classic CAN data frame (11-bit id)."""

    arbitration_id: int
    data: bytes


@dataclass(frozen=True)
class ModuleState:
    """A decoded CubeState word."""

    word: int

    @property
    def flags(self) -> StateFlag:
        return StateFlag(self.word & _ALL_STATE_BITS)

    def has(self, flag: StateFlag) -> bool:
        return bool(self.word & flag)

    @property
    def faulted(self) -> bool:
        return bool(self.word & FAULT_FLAGS)

    @property
    def halted(self) -> bool:
        return self.has(StateFlag.HALTED)

    @property
    def homed(self) -> bool:
        return self.has(StateFlag.HOME_OK)

    @property
    def moving(self) -> bool:
        return self.has(StateFlag.MOTION)

    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in StateFlag if self.word & f)


def decode_state(word: int) -> ModuleState:
    if not 0 <= word <= 0xFFFFFFFF:
        raise PowerCubeProtocolError(f'state word {word} out of 32-bit range')
    return ModuleState(word)


# ---- replies ------------------------------------------------------------------------------


@dataclass(frozen=True)
class CommandAck:
    """ACK of RESET / HOME / HALT (or another parameterless command)."""

    module_id: int
    command: int

    @property
    def key(self) -> tuple[int, int, int | None]:
        return (self.module_id, self.command, None)


@dataclass(frozen=True)
class ParamValue:
    """Answer to GET_EXTENDED: the parameter's value (a tuple for PosStateDio)."""

    module_id: int
    param: int
    value: float | int | tuple | bytes

    @property
    def key(self) -> tuple[int, int, int | None]:
        return (self.module_id, Command.GET_EXTENDED, self.param)


@dataclass(frozen=True)
class SetAck:
    """Answer to SET_EXTENDED."""

    module_id: int
    param: int
    ok: bool

    @property
    def key(self) -> tuple[int, int, int | None]:
        return (self.module_id, Command.SET_EXTENDED, self.param)


@dataclass(frozen=True)
class MotionAck:
    """Answer to SET_MOTION; the extended variant carries the pre-step position and state."""

    module_id: int
    mode: int
    position_rad: float | None = None
    short_state: int | None = None
    dio: int | None = None

    @property
    def key(self) -> tuple[int, int, int | None]:
        return (self.module_id, Command.SET_MOTION, self.mode)


Ack = CommandAck | ParamValue | SetAck | MotionAck


def is_ack_id(arbitration_id: int) -> bool:
    return ACK_BASE_ID + MIN_MODULE_ID <= arbitration_id <= ACK_BASE_ID + MAX_MODULE_ID


def decode_ack(arbitration_id: int, data: bytes) -> Ack:
    """Decode a module -> host frame; raise PowerCubeProtocolError for anything else."""
    data = bytes(data)
    if not is_ack_id(arbitration_id):
        raise PowerCubeProtocolError(f'id 0x{arbitration_id:03X} is not an ACK id')
    module_id = arbitration_id - ACK_BASE_ID
    if not 1 <= len(data) <= 8:
        raise PowerCubeProtocolError(f'ACK from module {module_id} has DLC {len(data)}')
    command = data[0]
    if command in (Command.RESET, Command.HOME, Command.HALT, Command.RECALC_PID):
        return CommandAck(module_id, command)
    if len(data) < 2:
        raise PowerCubeProtocolError(f'ACK 0x{command:02X} from module {module_id} too short')
    sub = data[1]
    if command == Command.GET_EXTENDED:
        fmt = PARAM_FORMATS.get(sub)
        if fmt is None:
            return ParamValue(module_id, sub, data[2:])
        size = struct.calcsize(fmt)
        if len(data) < 2 + size:
            raise PowerCubeProtocolError(
                f'parameter 0x{sub:02X} from module {module_id}: {len(data) - 2} value bytes, '
                f'need {size}')
        values = struct.unpack_from(fmt, data, 2)
        return ParamValue(module_id, sub, values[0] if len(values) == 1 else values)
    if command == Command.SET_EXTENDED:
        return SetAck(module_id, sub, len(data) < 3 or data[2] == ACK_OK)
    if command == Command.SET_MOTION:
        if sub not in _MODE_VALUES:
            raise PowerCubeProtocolError(f'unknown motion mode 0x{sub:02X} from {module_id}')
        if sub in EXTENDED_ACK_MODES:
            if len(data) != 8:
                raise PowerCubeProtocolError(
                    f'extended motion ACK from module {module_id} has DLC {len(data)}')
            pos, state, dio = struct.unpack_from('<fBB', data, 2)
            return MotionAck(module_id, sub, pos, state, dio)
        return MotionAck(module_id, sub)
    raise PowerCubeProtocolError(f'unknown ACK command 0x{command:02X} from module {module_id}')


# ---- requests ------------------------------------------------------------------------------


def _check_id(module_id: int) -> None:
    if not MIN_MODULE_ID <= module_id <= MAX_MODULE_ID:
        raise ValueError(f'module id {module_id} outside {MIN_MODULE_ID}..{MAX_MODULE_ID}')


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f'{name} must be finite, got {value}')


def encode_command(module_id: int, command: Command) -> Frame:
    """RESET, HOME or HALT for one module."""
    _check_id(module_id)
    if command not in (Command.RESET, Command.HOME, Command.HALT, Command.RECALC_PID):
        raise ValueError(f'{command!r} is not a per-module parameterless command')
    return Frame(PUT_BASE_ID + module_id, bytes([command]))


def encode_get(module_id: int, param: int) -> Frame:
    _check_id(module_id)
    return Frame(GET_BASE_ID + module_id, bytes([Command.GET_EXTENDED, param]))


def encode_set(module_id: int, param: int, value: float | int) -> Frame:
    _check_id(module_id)
    fmt = PARAM_FORMATS.get(param)
    if fmt is None or len(fmt) != 2:
        raise ValueError(f'parameter 0x{param:02X} cannot be written with a scalar')
    if fmt == '<f':
        _check_finite(f'parameter 0x{param:02X}', float(value))
    payload = struct.pack(fmt, value)
    return Frame(PUT_BASE_ID + module_id, bytes([Command.SET_EXTENDED, param]) + payload)


def encode_motion(module_id: int, mode: MotionMode, value: float | int,
                  time_ms: int | None = None) -> Frame:
    _check_id(module_id)
    mode = MotionMode(mode)
    if mode in _FLOAT_MODES:
        _check_finite('motion value', float(value))
        payload = struct.pack('<f', value)
    elif mode in _TIMED_MODES:
        if time_ms is None or not 0 <= time_ms <= 0xFFFF:
            raise ValueError('step motions need 0 <= time_ms <= 65535')
        if mode in (MotionMode.FSTEP, MotionMode.FSTEP_ACK):
            _check_finite('motion value', float(value))
            payload = struct.pack('<fH', value, time_ms)
        else:
            payload = struct.pack('<iH', int(value), time_ms)
    elif mode in _INT_MODES:
        payload = struct.pack('<i', int(value))
    elif mode in _SHORT_MODES:
        payload = struct.pack('<h', int(value))
    else:  # pragma: no cover - every mode is in one set
        raise ValueError(f'unsupported mode {mode!r}')
    return Frame(PUT_BASE_ID + module_id, bytes([Command.SET_MOTION, mode]) + payload)


def encode_broadcast(command: Command, payload: bytes = b'') -> Frame:
    """RESET_ALL / HOME_ALL / HALT_ALL / WATCHDOG / START_MOVE to every module (no reply)."""
    return Frame(BROADCAST_ID, bytes([command]) + bytes(payload))


def request_key(frame: Frame) -> tuple[int, int, int | None] | None:
    """The (id, command, parameter) an ACK to `frame` will carry; None if none is expected."""
    aid, data = frame.arbitration_id, frame.data
    if aid == BROADCAST_ID or not data:
        return None
    if PUT_BASE_ID + MIN_MODULE_ID <= aid <= PUT_BASE_ID + MAX_MODULE_ID:
        module_id = aid - PUT_BASE_ID
    elif GET_BASE_ID + MIN_MODULE_ID <= aid <= GET_BASE_ID + MAX_MODULE_ID:
        module_id = aid - GET_BASE_ID
    else:
        return None
    command = data[0]
    if command in (Command.GET_EXTENDED, Command.SET_EXTENDED, Command.SET_MOTION):
        return (module_id, command, data[1] if len(data) > 1 else None)
    return (module_id, command, None)
