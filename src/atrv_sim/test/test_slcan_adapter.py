"""SlcanAdapter on a real pty: the Lawicel commands python-can sends, and python-can itself."""

import can
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from atrv_common.waiting import wait_until
from atrv_sim.pty_device import PtyDevice
from atrv_sim.slcan_adapter import SlcanAdapter


@pytest.fixture
def adapter(tmp_path):
    dev = PtyDevice(tmp_path / 'can0')
    ad = SlcanAdapter(dev)
    frames = []
    ad.add_listener(lambda aid, data, ext: frames.append((aid, data, ext)))
    ad.start()
    yield ad, frames, tmp_path / 'can0'
    ad.stop()
    dev.close()


def _exchange(port, line: bytes, expect: int = 1) -> bytes:
    port.write(line)
    out = b''
    while out.count(b'\r') + out.count(b'\a') < expect:
        chunk = port.read(1)
        assert chunk, f'no answer to {line!r} (got {out!r})'
        out += chunk
    return out


def test_lawicel_commands(adapter):
    ad, frames, path = adapter
    with serial.serial_for_url(str(path), timeout=1.0) as port:
        assert _exchange(port, b'O\r') == b'\a'  # no bit rate yet
        assert _exchange(port, b'S6\r') == b'\r' and ad.bitrate == 500000
        assert _exchange(port, b'O\r') == b'\r' and ad.is_channel_open
        assert _exchange(port, b'S4\r') == b'\a'  # not while open
        assert _exchange(port, b'V\r') == b'V1013\r'
        assert _exchange(port, b't0CD20A27\r') == b'z\r'
        assert frames == [(0x0CD, b'\x0a\x27', False)]
        for bad in (b't0CD\r', b'tXYZ1AA\r', b't0CD3AABB\r', b'\xff\xfe\r', b'Q\r'):
            assert _exchange(port, bad) == b'\a'
        assert len(frames) == 1
        ad.send_frame(0x0AD, b'\x00')
        assert port.read(7) == b't0AD100'
        assert _exchange(port, b'\r') == b'\r'


def test_python_can_slcan_talks_to_it(adapter):
    ad, frames, path = adapter
    bus = can.Bus(interface='slcan', channel=str(path), bitrate=500000, sleep_after_open=0)
    try:
        bus.send(can.Message(arbitration_id=0x0ED, data=b'\x00', is_extended_id=False))
        wait_until(lambda: frames, 2.0, 'the frame on the bus side')
        assert (0x0ED, b'\x00', False) in frames and ad.bitrate == 500000
        ad.send_frame(0x0AD, b'\x00')
        msg = bus.recv(timeout=2.0)
        assert msg is not None and msg.arbitration_id == 0x0AD and bytes(msg.data) == b'\x00'
    finally:
        bus.shutdown()
    # python-can closes the channel ('C') on shutdown
    wait_until(lambda: not ad.is_channel_open, 2.0, 'the channel closed')


def test_unplug_and_a_fresh_adapter_needs_the_open_sequence_again(adapter):
    ad, frames, path = adapter
    bus = can.Bus(interface='slcan', channel=str(path), bitrate=500000, sleep_after_open=0)
    ad.unplug()
    assert not path.exists() and ad.stats.unplugs == 1
    with pytest.raises(can.CanOperationError):   # the host's reads fail, as on USB
        bus.recv(timeout=0.5)
    with pytest.raises(can.CanOperationError):   # ... and so does its closing 'C'
        bus.shutdown()
    bus.serialPortOrig.close()                    # python-can skipped this after the error
    ad.plug_in()
    assert path.exists() and not ad.is_channel_open and ad.bitrate is None
    bus = can.Bus(interface='slcan', channel=str(path), bitrate=500000, sleep_after_open=0)
    try:
        bus.send(can.Message(arbitration_id=0x0ED, data=b'\x01', is_extended_id=False))
        wait_until(lambda: (0x0ED, b'\x01', False) in frames, 2.0, 'the frame after plug-in')
        assert ad.is_channel_open
    finally:
        bus.shutdown()


@settings(max_examples=40)
@given(st.binary(max_size=40))
def test_fuzz_adapter_lines_never_kill_it(tmp_path_factory, junk):
    path = tmp_path_factory.mktemp('fz') / 'can0'
    dev = PtyDevice(path)
    ad = SlcanAdapter(dev)
    frames = []
    ad.add_listener(lambda aid, data, ext: frames.append((aid, data, ext)))

    def feed(data: bytes) -> None:   # the parser directly, no threads needed
        for b in data:
            if b == 0x0D:
                line, ad._buf = bytes(ad._buf), bytearray()
                ad._handle_line(line)
            else:
                ad._buf.append(b)
    try:
        feed(junk + b'\r')
        assert ad.stats.lines == junk.count(b'\r') + 1
        # still alive: closed, set up and opened again, it passes a frame to the bus
        feed(b'C\rS6\rO\rt0CD20A27\r')
        assert frames[-1] == (0x0CD, b'\x0a\x27', False) and ad.bitrate == 500000
    finally:
        dev.close()
