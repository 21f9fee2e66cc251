"""A serial transport shared by the rFLEX and Firmata links.

Like python-can's BusABC, the base class owns the hard, shared part (opening with
`serial_for_url`, a reader thread, write pacing, reconnect with backoff, statistics) and a
subclass only turns received bytes into messages in `_on_bytes`. Closing is idempotent and the
link is a context manager. Nothing here knows a protocol.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import serial


class LinkError(Exception):
    """The serial port could not be opened or used."""


@dataclass
class LinkStats:
    """Counters a driver reports in /diagnostics."""

    connected: bool = False
    bytes_rx: int = 0
    bytes_tx: int = 0
    writes_dropped: int = 0
    connects: int = 0
    disconnects: int = 0
    last_error: str = ''

    def as_dict(self) -> dict[str, str]:
        return {k: str(v) for k, v in self.__dict__.items()}


class SerialLink:
    """A serial port that keeps itself open.

    `open()` makes the first attempt and raises LinkError if it fails (a missing device at
    configure time is a configuration error); after that the reader thread reopens the port with
    exponential backoff whenever it disappears, so a driver survives a USB replug.
    """

    def __init__(self, url: str, baudrate: int, *, write_gap_s: float = 0.0,
                 reconnect_min_s: float = 0.05, reconnect_max_s: float = 1.0,
                 read_timeout_s: float = 0.02,
                 on_connect: Callable[[], None] | None = None) -> None:
        self.url = url
        self.baudrate = baudrate
        self.write_gap_s = write_gap_s
        self.reconnect_min_s = reconnect_min_s
        self.reconnect_max_s = reconnect_max_s
        self.read_timeout_s = read_timeout_s
        self.stats = LinkStats()
        self._on_connect = on_connect
        self._port: serial.SerialBase | None = None
        self._write_lock = threading.Lock()
        self._last_write = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- subclass hook -------------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        """Feed received bytes to the protocol decoder (called on the reader thread)."""
        raise NotImplementedError

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        if self._thread is not None:
            return
        self._connect()
        self._stop.clear()
        self._thread = threading.Thread(target=self._reader, name=f'link:{self.url}', daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._drop_port('closed')

    def __enter__(self) -> SerialLink:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        return self._port is not None

    # -- I/O -----------------------------------------------------------------------------------
    def write(self, data: bytes) -> bool:
        """Write `data` at least `write_gap_s` after the last write; False if the port is down."""
        with self._write_lock:
            port = self._port
            if port is None:
                self.stats.writes_dropped += 1
                return False
            wait = self._last_write + self.write_gap_s - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            try:
                port.write(data)
            except (serial.SerialException, OSError) as exc:
                self.stats.writes_dropped += 1
                self.stats.last_error = f'write: {exc}'
                return False
            self._last_write = time.monotonic()
            self.stats.bytes_tx += len(data)
            return True

    def _connect(self) -> None:
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baudrate,
                                         timeout=self.read_timeout_s, write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.stats.last_error = f'open {self.url}: {exc}'
            raise LinkError(self.stats.last_error) from exc
        self._port = port
        self.stats.connected = True
        self.stats.connects += 1
        if self._on_connect is not None:
            self._on_connect()

    def _drop_port(self, reason: str) -> None:
        port, self._port = self._port, None
        if port is not None:
            self.stats.connected = False
            self.stats.disconnects += 1
            self.stats.last_error = reason
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    def _reader(self) -> None:
        backoff = self.reconnect_min_s
        while not self._stop.is_set():
            port = self._port
            if port is None:
                try:
                    self._connect()
                    backoff = self.reconnect_min_s
                except LinkError:
                    self._stop.wait(backoff)
                    backoff = min(backoff * 2.0, self.reconnect_max_s)
                continue
            try:
                data = port.read(max(1, port.in_waiting or 1))
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                # A vanished pty raises OSError(EIO); pyserial may also fail inside read with
                # TypeError/AttributeError once the fd is gone.
                if not self._stop.is_set():
                    self._drop_port(f'read: {exc}')
                continue
            if data:
                self.stats.bytes_rx += len(data)
                self._on_bytes(data)
