"""Firmata codec: vectors from the Firmata protocol and fuzzing of the incremental decoder."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from clutch_arm_driver.firmata_codec import (
    DigitalPortReport,
    FirmataDecoder,
    FirmataProtocolError,
    FirmwareReport,
    PinMode,
    PinStateReport,
    ProtocolVersion,
    decode_message,
    encode_digital_port,
    encode_query_firmware,
    encode_query_pin_state,
    encode_report_digital,
    encode_set_digital_pin,
    encode_set_pin_mode,
)

FIRMWARE = bytes([0xF0, 0x79, 2, 5]) + b''.join(bytes([ord(c), 0]) for c in 'Std') + b'\xf7'


def test_encoders():
    assert encode_set_pin_mode(8, PinMode.OUTPUT) == b'\xf4\x08\x01'
    assert encode_digital_port(1, 0b0000_0011) == b'\x91\x03\x00'
    assert encode_digital_port(0, 0x80) == b'\x90\x00\x01'
    assert encode_report_digital(0, True) == b'\xd0\x01'
    assert encode_set_digital_pin(10, True) == b'\xf5\x0a\x01'
    assert encode_query_firmware() == b'\xf0\x79\xf7'
    with pytest.raises(ValueError):
        encode_set_pin_mode(200, PinMode.INPUT)


def test_decode_vectors():
    assert decode_message(b'\x90\x0c\x00') == DigitalPortReport(0, 0x0C)
    report = decode_message(b'\x90\x04\x01')
    assert report.mask == 0x84 and report.pin(2) and not report.pin(3) and report.pin(7)
    assert decode_message(b'\xf9\x02\x05') == ProtocolVersion(2, 5)
    assert encode_query_pin_state(4) == b'\xf0\x6d\x04\xf7'
    assert decode_message(b'\xf0\x6e\x04\x00\x01\xf7') == PinStateReport(4, PinMode.INPUT, 1)
    assert decode_message(FIRMWARE) == FirmwareReport(2, 5, 'Std')
    with pytest.raises(FirmataProtocolError):
        decode_message(b'\x90\x0c')
    with pytest.raises(FirmataProtocolError):
        decode_message(b'\x05\x90\x0c\x00')


def test_decoder_resyncs_after_garbage_and_cut_sysex():
    d = FirmataDecoder()
    out = d.feed(b'\x01\x02\xf0\x79\x02' + b'\x90\x0c\x00' + b'\xa5\x33' + FIRMWARE)
    assert out == [DigitalPortReport(0, 0x0C), FirmwareReport(2, 5, 'Std')]
    assert d.discarded_bytes >= 5


def test_decoder_handles_split_messages():
    d = FirmataDecoder()
    assert d.feed(b'\x90') == []
    assert d.feed(b'\x0c') == []
    assert d.feed(b'\x00') == [DigitalPortReport(0, 0x0C)]


@given(st.binary(max_size=300))
def test_fuzz_decoder_never_raises_and_recovers(junk):
    d = FirmataDecoder()
    d.feed(junk)  # must not raise
    # whatever came before, a complete sysex-closing byte plus a message decodes again
    out = d.feed(b'\xf7\x90\x0c\x00')
    assert out[-1] == DigitalPortReport(0, 0x0C)


@given(st.binary(max_size=40))
def test_fuzz_decode_message_raises_only_its_error(data):
    try:
        decode_message(data)
    except FirmataProtocolError:
        pass
