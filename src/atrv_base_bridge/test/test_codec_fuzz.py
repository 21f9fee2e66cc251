"""Fuzz: arbitrary bytes raise nothing but RflexError and never stop later packets parsing."""

from hypothesis import given
from hypothesis import strategies as st

from atrv_base_bridge import codec
from atrv_base_bridge.codec import Packet, RflexError, RflexProtocolError, StreamDecoder

packets = st.builds(Packet, port=st.integers(0, 255), opcode=st.integers(0, 255),
                    data=st.binary(max_size=64), seq_id=st.integers(0, 255))
noisy = st.lists(st.one_of(st.binary(max_size=40), st.sampled_from(
    [b'\x1b', b'\x1b\x02', b'\x1b\x03', b'\x1b\x00', b'\x1b\x01', b'\x7c'])), max_size=12).map(
        b''.join)


@given(st.binary(max_size=600))
def test_decode_packet_raises_only_protocol_errors(data):
    try:
        codec.decode_packet(data)
    except RflexProtocolError:
        pass


@given(st.binary(max_size=600))
def test_typed_parsers_raise_only_codec_errors(data):
    for port, opcode in ((1, 1), (2, 33), (5, 1), (3, 0), (2, 7), (2, 34), (5, 0), (2, 10)):
        packet = Packet(port, opcode, data[:255])
        for parse in (codec.parse_from_base, codec.parse_from_host):
            try:
                parse(packet)
            except RflexError:
                pass


@given(noisy, packets, st.integers(1, 50))
def test_valid_packet_after_garbage_always_parses(garbage, packet, chunk):
    dec = StreamDecoder()
    stream = garbage + codec.encode_packet(packet) + codec.encode_packet(packet)
    out = []
    for i in range(0, len(stream), chunk):
        out += dec.feed(stream[i:i + chunk])
    # the garbage may hide the first copy only if it left a frame open; never the second
    assert out[-1] == packet


@given(st.lists(packets, max_size=8))
def test_stream_of_packets_round_trips(batch):
    wire = b''.join(codec.encode_packet(p) for p in batch)
    assert StreamDecoder().feed(wire) == batch


@given(st.integers(0, 1), st.integers(0, 2**31), st.integers(0, 2**31), st.integers(0, 2**31),
       st.booleans())
def test_escape_avoidance_always_yields_an_unstuffable_packet(axis, speed, accel, torque, fwd):
    cmd = codec.AxisCommand(axis, speed, accel, torque, fwd)
    fixed = codec.avoid_escape_bytes(cmd)
    assert not codec.needs_stuffing(codec.axis_set_dir(fixed))
    assert 0 <= fixed.speed_raw - speed < 0x01010102
    assert fixed.forward == fwd
