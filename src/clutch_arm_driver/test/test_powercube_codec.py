"""PowerCube codec: byte vectors from docs/hardware-protocols.md, plus fuzz."""

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from clutch_arm_driver.powercube_codec import (
    FAULT_FLAGS,
    Command,
    CommandAck,
    MotionAck,
    MotionMode,
    Param,
    ParamValue,
    PowerCubeProtocolError,
    SetAck,
    StateFlag,
    decode_ack,
    decode_state,
    encode_broadcast,
    encode_command,
    encode_get,
    encode_motion,
    encode_set,
    request_key,
)


def test_ids_follow_the_reference_table():
    assert encode_get(13, Param.CUBE_STATE).arbitration_id == 0x0C0 + 13
    assert encode_command(13, Command.RESET).arbitration_id == 0x0E0 + 13
    assert encode_broadcast(Command.HALT).arbitration_id == 0x100


def test_request_vectors():
    assert encode_get(13, Param.CUBE_STATE).data == bytes([0x0A, 0x27])
    assert encode_command(12, Command.HOME).data == b'\x01'
    assert encode_command(12, Command.HALT).data == b'\x02'
    assert encode_set(11, Param.TARGET_VEL, 0.5).data == b'\x08\x4f' + struct.pack('<f', 0.5)
    frame = encode_motion(11, MotionMode.FRAMP, 1.0)
    assert frame.data == bytes([0x0B, 0x04]) + struct.pack('<f', 1.0)
    assert encode_motion(11, MotionMode.FSTEP, 1.0, time_ms=500).data[-2:] == b'\xf4\x01'
    assert encode_broadcast(Command.WATCHDOG).data == b'\x07'
    assert request_key(encode_get(13, Param.ACT_POS)) == (13, 0x0A, 0x3C)
    assert request_key(encode_command(13, Command.RESET)) == (13, 0x00, None)
    assert request_key(encode_broadcast(Command.HALT)) is None


def test_bad_requests_are_value_errors():
    with pytest.raises(ValueError):
        encode_get(0, Param.ACT_POS)
    with pytest.raises(ValueError):
        encode_get(32, Param.ACT_POS)
    with pytest.raises(ValueError):
        encode_motion(11, MotionMode.FRAMP, math.nan)
    with pytest.raises(ValueError):
        encode_set(11, Param.TARGET_ACC, math.inf)
    with pytest.raises(ValueError):
        encode_set(11, Param.POS_STATE_DIO, 1.0)


def test_ack_vectors():
    assert decode_ack(0x0AD, b'\x00') == CommandAck(13, Command.RESET)
    ack = decode_ack(0x0AD, b'\x0a\x27' + struct.pack('<I', 0x8002))
    assert ack == ParamValue(13, Param.CUBE_STATE, 0x8002)
    assert ack.key == (13, 0x0A, 0x27)
    assert decode_ack(0x0AC, b'\x08\x4f\x64') == SetAck(12, 0x4F, True)
    assert decode_ack(0x0AB, b'\x0b\x04\x64') == MotionAck(11, 0x04)
    ext = decode_ack(0x0AB, b'\x0b\x0e' + struct.pack('<f', 0.25) + b'\x30\x00')
    assert ext.position_rad == 0.25 and ext.short_state == 0x30 and ext.key == (11, 0x0B, 0x0E)
    pos, state, dio = decode_ack(0x0AB, b'\x0a\x62' + struct.pack('<fBB', -1.5, 1, 2)).value
    assert (pos, state, dio) == (-1.5, 1, 2)


@pytest.mark.parametrize('aid,data', [
    (0x0AD, b''), (0x0AD, b'\xff\x00'), (0x0AD, b'\x0a\x27\x01'), (0x0AD, b'\x0b\x0e\x00'),
    (0x0AD, b'\x0b\x55\x64'), (0x0E0 + 13, b'\x00'), (0x0A0, b'\x00'), (0x0AD, b'\x0a'),
])
def test_malformed_acks_raise_protocol_error(aid, data):
    with pytest.raises(PowerCubeProtocolError):
        decode_ack(aid, data)


def test_state_word_flags():
    state = decode_state(0x1 | 0x2 | 0x800 | 0x8000)
    assert state.faulted and state.homed and state.moving and not state.halted
    assert state.names() == ('ERROR', 'HOME_OK', 'MOTION', 'RAMP_END')
    assert decode_state(StateFlag.HALTED).halted
    assert not decode_state(StateFlag.HALTED).faulted
    with pytest.raises(PowerCubeProtocolError):
        decode_state(-1)


@given(st.integers(0, 0x7FF), st.binary(max_size=12))
def test_fuzz_decode_ack_raises_only_protocol_errors(aid, data):
    try:
        ack = decode_ack(aid, data)
    except PowerCubeProtocolError:
        return
    assert ack.module_id == aid - 0x0A0
    assert ack.key[1] == data[0]


@given(st.integers(0, 0xFFFFFFFF))
def test_fuzz_state_words_decode(word):
    state = decode_state(word)
    assert int(state.flags) & ~word == 0
    assert state.faulted == bool(word & FAULT_FLAGS)
    assert state.homed == bool(word & 0x2)
