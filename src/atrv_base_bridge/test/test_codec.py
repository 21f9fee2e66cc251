"""rFLEX codec pinned to the reference's example packet, plus round trips and error cases."""

import pytest

from atrv_base_bridge import codec
from atrv_base_bridge.codec import (
    AxisCommand,
    DioReport,
    MotorReport,
    Packet,
    RflexChecksumError,
    RflexError,
    RflexFramingError,
    RflexPayloadError,
    StreamDecoder,
    SysStatus,
)
from atrv_base_bridge.conversions import (
    RflexScale,
    axis_command,
    battery_raw,
    battery_volts,
    wrap_delta_i32,
)

# docs/hardware-protocols.md, rFLEX: translation 0.5 m/s at 90810 units/m, accel 0.7 m/s^2,
# torque 30000, forward.
REFERENCE_EXAMPLE = bytes.fromhex(
    '1b 02 02 00 07 0e 00 00 00 b1 5d 00 00 f8 4f 00 00 75 30 01 14 1b 03')
ATRV_JR = RflexScale(distance_units_per_m=90810.0, angle_units_per_rad=37000.0)


def test_reference_example_packet_encodes_byte_for_byte():
    cmd = axis_command(0, 0.5, 0.7, 30000, ATRV_JR)
    assert cmd == AxisCommand(axis=0, speed_raw=45405, accel_raw=63567, torque_raw=30000,
                              forward=True)
    assert codec.encode_packet(codec.axis_set_dir(cmd)) == REFERENCE_EXAMPLE
    assert codec.encode_packet(codec.axis_set_dir(cmd), stuffing=False) == REFERENCE_EXAMPLE


def test_reference_example_packet_decodes():
    packet = codec.decode_packet(REFERENCE_EXAMPLE)
    assert (packet.port, packet.opcode, packet.seq_id) == (codec.MOT, codec.MOT_AXIS_SET_DIR, 0)
    assert codec.checksum(REFERENCE_EXAMPLE[2:-3]) == 0x14
    assert codec.parse_from_host(packet) == AxisCommand(0, 45405, 63567, 30000, True)


def test_negative_velocity_sets_direction_zero():
    cmd = axis_command(1, -0.5, 2.6, 35000, RflexScale())
    assert cmd.forward is False and cmd.speed_raw == round(0.5 * 37781)


def test_zero_speed_workaround_sends_one():
    assert axis_command(0, 0.0, 0.7, 1, RflexScale(), zero_speed_workaround=True).speed_raw == 1
    assert axis_command(0, 0.0, 0.7, 1, RflexScale()).speed_raw == 0


def test_non_finite_set_point_is_refused():
    with pytest.raises(ValueError):
        axis_command(0, float('nan'), 0.7, 1, RflexScale())


@pytest.mark.parametrize('data', [b'\x1b', b'\x7c', b'\x1b\x7c\x1b\x00\x01\x02\x03',
                                  bytes(range(255))])
def test_stuffing_round_trip(data):
    packet = Packet(codec.MOT, 99, data, seq_id=0x1B)
    wire = codec.encode_packet(packet)
    inner = wire[2:-2]
    # every ESC inside the frame is followed by a stuffing code, never STX/ETX
    for i, byte in enumerate(inner):
        if byte == 0x1B:
            assert inner[i + 1] in (0x00, 0x01)
    assert codec.decode_packet(wire) == packet
    assert StreamDecoder().feed(wire) == [packet]


def test_stuffing_matches_reference_rules():
    packet = Packet(1, 2, b'\x1b\x7c')
    body = bytes((1, 0, 2, 2, 0x1B, 0x7C))
    assert codec.encode_packet(packet) == (
        b'\x1b\x02\x01\x00\x02\x02\x1b\x00\x7c\x1b\x01' + bytes((codec.checksum(body),))
        + b'\x1b\x03')


def test_unstuffed_packet_with_escape_is_refused():
    with pytest.raises(RflexPayloadError):
        codec.encode_packet(Packet(1, 2, b'\x1b'), stuffing=False)


def test_decode_errors_are_typed():
    bad_sum = bytearray(REFERENCE_EXAMPLE)
    bad_sum[-3] ^= 0xFF
    with pytest.raises(RflexChecksumError):
        codec.decode_packet(bytes(bad_sum))
    with pytest.raises(RflexFramingError):
        codec.decode_packet(REFERENCE_EXAMPLE[:-1])
    with pytest.raises(RflexFramingError):  # length field lies
        codec.decode_packet(REFERENCE_EXAMPLE[:5] + b'\x0d' + REFERENCE_EXAMPLE[6:])
    with pytest.raises(RflexFramingError):
        codec.decode_packet(b'\x1b\x02\x01\x00\x01\x00\x1b\x05\x1b\x03')
    assert issubclass(RflexFramingError, RflexError)


def test_reports_round_trip():
    report = MotorReport(rv=0, timestamp=123, axis=1, position=-5, velocity=-37781,
                         accel=100000, torque=35000)
    assert codec.parse_from_base(codec.decode_packet(codec.encode_packet(
        codec.motor_report(report, seq_id=7)))) == report
    status = SysStatus(timestamp=9, volts_raw=battery_raw(26.4), brake_on=True)
    assert codec.parse_from_base(codec.sys_status_reply(status)) == status
    assert battery_volts(status.volts_raw) == pytest.approx(26.4)
    dio = DioReport(timestamp=1, address=0x40, state=0x0003)
    assert codec.parse_from_base(codec.dio_report(dio)) == dio


def test_host_commands_parse():
    req = codec.parse_from_host(codec.report_request(100000, 3))
    assert req == codec.ReportRequest(100000, 3)
    assert codec.parse_from_host(codec.dio_reports_request(0)) == codec.DioReportRequest(0)
    assert codec.parse_from_host(codec.brake(True)).opcode == codec.MOT_BRAKE_SET
    assert codec.parse_from_host(codec.brake(False)).opcode == codec.MOT_BRAKE_RELEASE
    assert codec.sonar_run(False).seq_id == 4 and codec.sonar_run(False).data[-1] == 0


def test_wrong_payload_length_is_a_payload_error():
    with pytest.raises(RflexPayloadError):
        codec.parse_from_base(Packet(codec.MOT, codec.MOT_SYSTEM_REPORT, b'\x00' * 24))
    assert codec.parse_from_base(Packet(codec.IR, 0, b'')) is None


def test_avoid_escape_bytes_removes_every_escape():
    # 0x1b in the low byte of speed, 0x1b1b in accel: the fallback must dodge all of them
    cmd = AxisCommand(1, 0x11B, 0x1B1B, 35000, True)
    fixed = codec.avoid_escape_bytes(cmd)
    assert not codec.needs_stuffing(codec.axis_set_dir(fixed))
    assert abs(fixed.speed_raw - cmd.speed_raw) <= 2
    codec.encode_packet(codec.axis_set_dir(fixed), stuffing=False)  # does not raise


def test_stream_decoder_resyncs_after_garbage_and_counts():
    dec = StreamDecoder()
    good = codec.encode_packet(codec.report_request(100000, 3))
    stream = b'hello\x1b' + b'\x1b\x02\x02\x00\x05' + good + b'\x1b\x1b' + good
    assert dec.feed(stream) == [codec.report_request(100000, 3)] * 2
    assert dec.stats.framing_errors >= 1 and dec.stats.bytes_discarded > 0


def test_stream_decoder_split_anywhere():
    good = codec.encode_packet(Packet(2, 7, b'\x1b\x7c\x1b'))
    for cut in range(len(good)):
        dec = StreamDecoder()
        assert dec.feed(good[:cut]) + dec.feed(good[cut:]) == [Packet(2, 7, b'\x1b\x7c\x1b')]


def test_wrap_delta():
    assert wrap_delta_i32(-2**31, 2**31 - 1) == 1
    assert wrap_delta_i32(5, 10) == -5
