"""RflexLink on real ptys (os.openpty; the driver package does not import atrv_sim)."""

import os
import threading
import time
import tty

import pytest

from atrv_base_bridge import codec
from atrv_base_bridge.codec import RflexLinkError
from atrv_base_bridge.link import RflexLink
from atrv_common.waiting import wait_until


class Pty:
    """A pty whose slave is reached through a symlink we can remove and recreate."""

    def __init__(self, link_path):
        self.link_path = link_path
        self.master = self.slave = -1
        self.up()

    def up(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        if os.path.lexists(self.link_path):
            os.unlink(self.link_path)
        os.symlink(os.ttyname(self.slave), self.link_path)

    def down(self):
        os.unlink(self.link_path)
        os.close(self.master)
        os.close(self.slave)

    def read_packets(self, count, timeout_s=2.0):
        """The next `count` packets the link wrote, decoded as they arrive (bounded wait)."""
        os.set_blocking(self.master, False)
        self.decoder, packets = codec.StreamDecoder(), []

        def arrived():
            try:
                packets.extend(self.decoder.feed(os.read(self.master, 4096)))
            except BlockingIOError:
                pass
            return len(packets) >= count
        wait_until(arrived, timeout_s, f'{count} packet(s) from the link')
        return packets


@pytest.fixture
def pty(tmp_path):
    p = Pty(str(tmp_path / 'rflex'))
    yield p
    for fd in (p.master, p.slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_missing_device_raises_link_error(tmp_path):
    link = RflexLink(str(tmp_path / 'nothing'))
    with pytest.raises(RflexLinkError, match='nothing'):
        link.open()


def test_packets_both_ways_with_garbage_in_between(pty):
    got = []
    lock = threading.Lock()

    def on_packet(p):
        with lock:
            got.append(p)

    with RflexLink(pty.link_path, on_packet=on_packet) as link:
        assert link.send(codec.report_request(100000, 3))
        assert pty.read_packets(1) == [codec.report_request(100000, 3)]
        assert pty.decoder.stats.bytes_discarded == 0
        report = codec.motor_report(codec.MotorReport(0, 1, 0, 0x1B1B7C, 0, 0, 0))
        os.write(pty.master, b'\x00garbage\x1b\x02\x99' + codec.encode_packet(report) + b'junk')
        wait_until(lambda: got, 2.0, 'a packet')
        assert got == [report]
        stats = link.statistics()
        assert int(stats['framing_errors']) >= 1 and int(stats['bytes_discarded']) > 0


def test_writes_are_paced(pty):
    with RflexLink(pty.link_path, write_gap_s=0.01) as link:
        start = time.monotonic()
        for _ in range(6):
            link.send(codec.sys_status_poll())
        assert time.monotonic() - start >= 0.045


def test_port_vanishes_and_returns(pty):
    connects = []
    got = []
    link = RflexLink(pty.link_path, on_packet=got.append, on_connect=lambda: connects.append(1),
                     reconnect_min_s=0.02, reconnect_max_s=0.1)
    link.open()
    try:
        pty.down()
        wait_until(lambda: not link.connected, 2.0, 'link notices the port is gone')
        assert not link.send(codec.sys_status_poll())
        pty.up()
        wait_until(lambda: link.connected, 3.0, 'link reconnects')
        assert len(connects) == 2 and link.stats.disconnects >= 1
        status = codec.sys_status_reply(codec.SysStatus(1, 2, False))
        os.write(pty.master, codec.encode_packet(status))
        wait_until(lambda: got == [status], 2.0, 'packets after the reconnect')
    finally:
        link.close()
        link.close()  # idempotent


def test_a_failing_packet_handler_does_not_kill_the_reader(pty):
    got = []

    def handler(p):
        got.append(p)
        if len(got) == 1:
            raise RuntimeError('boom')

    with RflexLink(pty.link_path, on_packet=handler) as link:
        wire = codec.encode_packet(codec.sys_status_reply(codec.SysStatus(1, 2, False)))
        os.write(pty.master, wire)
        wait_until(lambda: len(got) == 1, 2.0, 'first packet')
        os.write(pty.master, wire)
        wait_until(lambda: len(got) == 2, 2.0, 'second packet after the handler failed')
        assert link.statistics()['callback_errors'] == '1'
