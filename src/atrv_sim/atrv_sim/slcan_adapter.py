"""An SLCAN (Lawicel ASCII) USB-CAN adapter on a pseudo-terminal.

It answers what python-can's `slcan` interface sends: `C` close, `S0`..`S8` bit rate, `O` open
(or `L` listen-only), `V` / `N` version and serial queries, `F` status, and `t`/`T`/`r`/`R`
frames to transmit. OK is CR, an error is BEL; a transmitted frame is acknowledged with `z`
(`Z` for extended ids) as the Lawicel firmware does (python-can ignores both). Frames the
adapter receives from the bus are sent to the host as `tIIILDD..` lines while the channel is
open. The bus side is a list of listeners, each called with (arbitration_id, data, extended).

This module decodes SLCAN on its own, independent of the driver's code.
"""

from __future__ import annotations

import random
import threading
from collections.abc import Callable
from dataclasses import dataclass

from atrv_sim.pty_device import PtyDevice
from atrv_sim.workers import Workers

BITRATE_CODES = {'S0': 10000, 'S1': 20000, 'S2': 50000, 'S3': 100000, 'S4': 125000,
                 'S5': 250000, 'S6': 500000, 'S7': 750000, 'S8': 1000000}
OK = b'\r'
ERROR = b'\a'

FrameListener = Callable[[int, bytes, bool], None]


@dataclass(frozen=True)
class SlcanAdapterConfig:
    hardware_version: str = '10'
    software_version: str = '13'
    serial_number: str = 'A7RV'
    max_line_bytes: int = 64


@dataclass
class SlcanStats:
    lines: int = 0
    frames_from_host: int = 0
    frames_to_host: int = 0
    errors: int = 0
    garbage_injected: int = 0
    unplugs: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class SlcanAdapter:
    def __init__(self, device: PtyDevice, config: SlcanAdapterConfig | None = None) -> None:
        self.device = device
        self.config = config or SlcanAdapterConfig()
        self.bitrate: int | None = None
        self.is_channel_open = False
        self.listen_only = False
        self.stats = SlcanStats()
        self._listeners: list[FrameListener] = []
        self._buf = bytearray()
        self._write_lock = threading.Lock()
        self._workers = Workers()
        self._stop = self._workers.stop_event

    def add_listener(self, listener: FrameListener) -> None:
        self._listeners.append(listener)

    def start(self) -> None:
        self._workers.start((self._run, 'slcan'))

    def stop(self) -> None:
        self._workers.stop()

    # -- unplug --------------------------------------------------------------------------------
    def unplug(self) -> None:
        """The USB adapter vanishes: its device node goes, the host's reads fail (EIO)."""
        with self._write_lock:
            self.device.close()
            self.stats.unplugs += 1

    def plug_in(self) -> None:
        """A fresh adapter behind the same path: powered up closed, no bit rate set, so the
        host must run its open sequence again."""
        with self._write_lock:
            self.is_channel_open, self.listen_only, self.bitrate = False, False, None
            self._buf = bytearray()
            self.device.reopen()

    # -- host side -----------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            if not self.device.is_open:
                self._stop.wait(0.05)   # read() returns at once while unplugged
                continue
            data = self.device.read(timeout_s=0.05)
            if not data:
                continue
            for b in data:
                if b == 0x0D:
                    line, self._buf = bytes(self._buf), bytearray()
                    self._handle_line(line)
                elif len(self._buf) < self.config.max_line_bytes:
                    self._buf.append(b)
                else:  # an over-long line can never be valid: drop it, answer at its CR
                    self._buf = bytearray(b'?' * self.config.max_line_bytes)

    def _reply(self, data: bytes) -> None:
        with self._write_lock:
            self.device.write(data)

    def _handle_line(self, line: bytes) -> None:
        self.stats.lines += 1
        try:
            text = line.decode('ascii')
        except UnicodeDecodeError:
            self._error()
            return
        if not text:
            self._reply(OK)
            return
        cmd = text[0]
        if cmd in 'tTrR':
            self._host_frame(text)
        elif text in BITRATE_CODES:
            if self.is_channel_open:
                self._error()
            else:
                self.bitrate = BITRATE_CODES[text]
                self._reply(OK)
        elif text in ('O', 'L'):
            if self.is_channel_open or self.bitrate is None:
                self._error()
            else:
                self.is_channel_open, self.listen_only = True, text == 'L'
                self._reply(OK)
        elif text == 'C':
            self.is_channel_open = False
            self._reply(OK)
        elif text == 'V':
            self._reply(f'V{self.config.hardware_version}{self.config.software_version}\r'
                        .encode())
        elif text == 'N':
            self._reply(f'N{self.config.serial_number}\r'.encode())
        elif text == 'F':
            self._reply(b'F00\r')
        else:
            self._error()

    def _error(self) -> None:
        self.stats.errors += 1
        self._reply(ERROR)

    def _host_frame(self, text: str) -> None:
        extended = text[0] in 'TR'
        remote = text[0] in 'rR'
        id_len = 8 if extended else 3
        try:
            arbitration_id = int(text[1:1 + id_len], 16)
            dlc = int(text[1 + id_len], 10)
            payload = text[2 + id_len:]
            if len(text[1:1 + id_len]) != id_len or not 0 <= dlc <= 8:
                raise ValueError('bad header')
            data = b'' if remote else bytes.fromhex(payload)
            if not remote and len(data) != dlc:
                raise ValueError('length does not match DLC')
            if arbitration_id > (0x1FFFFFFF if extended else 0x7FF):
                raise ValueError('id out of range')
        except (ValueError, IndexError):
            self._error()
            return
        if not self.is_channel_open or self.listen_only:
            self._error()
            return
        self.stats.frames_from_host += 1
        self._reply(b'Z\r' if extended else b'z\r')
        if remote:
            return
        for listener in list(self._listeners):
            listener(arbitration_id, data, extended)

    # -- bus side ------------------------------------------------------------------------------
    def send_frame(self, arbitration_id: int, data: bytes) -> bool:
        """A frame from the bus to the host (dropped while the channel is closed)."""
        if not self.is_channel_open:
            return False
        line = f't{arbitration_id:03X}{len(data)}{bytes(data).hex().upper()}\r'.encode()
        self.stats.frames_to_host += 1
        self._reply(line)
        return True

    def inject_garbage(self, data: bytes | None = None, seed: int | None = None) -> int:
        """Send junk to the host: malformed SLCAN lines, nonsense CAN frames, stray bytes."""
        if data is None:
            rng = random.Random(seed)
            lines = [b'tZZZ8\r', b't0AD\r', b'tA0D3GG\r', b'x\r', b'\x00\xff\xfe\r',
                     b'T1\r', f't0A{rng.randint(0, 31):X}3{rng.randbytes(3).hex()}\r'.encode(),
                     f't{rng.randint(0, 0x7FF):03X}2{rng.randbytes(2).hex()}\r'.encode(),
                     b't0AD1FF\r', b'\a']
            data = b''.join(rng.sample(lines, len(lines)))
        self.stats.garbage_injected += len(data)
        self._reply(data)
        return len(data)
