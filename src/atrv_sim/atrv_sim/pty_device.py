"""A pseudo-terminal that looks like a device node to a driver.

The emulator holds the master side; the driver opens the slave through a stable symlink
(e.g. /tmp/atrv_sim/rflex -> /dev/pts/7) named in config/sim.yaml, exactly as it would open
/dev/ttyUSB0 on the robot. `close()` makes the device vanish (the driver's reads fail with EIO,
as on a USB unplug) and `reopen()` brings a new one up behind the same path.

After `watch_opens()` the device also sees the driver open and close it (inotify on the slave
node), as a USB-serial chip sees DTR: `poll_opens()` says how many opens happened since the
last call and keeps `host_openers` (how many host file descriptors hold the port now).
"""

from __future__ import annotations

import ctypes
import errno
import os
import select
import struct
import threading
import tty
from pathlib import Path

_IN_OPEN, _IN_CLOSE_WRITE, _IN_CLOSE_NOWRITE = 0x20, 0x08, 0x10
_EVENT = struct.Struct('iIII')


class _OpenWatch:
    """inotify on one device node: counts opens and closes by anyone (we open it first)."""

    def __init__(self) -> None:
        self._libc = ctypes.CDLL(None, use_errno=True)
        self.fd = self._libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
        if self.fd < 0:
            raise OSError(ctypes.get_errno(), 'inotify_init1 failed')
        self._wd = -1

    def watch(self, path: str) -> None:
        if self._wd >= 0:
            self._libc.inotify_rm_watch(self.fd, self._wd)
        self.events()   # drop what the old node reported
        self._wd = self._libc.inotify_add_watch(
            self.fd, os.fsencode(path), _IN_OPEN | _IN_CLOSE_WRITE | _IN_CLOSE_NOWRITE)
        if self._wd < 0:
            raise OSError(ctypes.get_errno(), f'inotify_add_watch {path} failed')

    def events(self) -> tuple[int, int]:
        """(opens, closes) since the last call."""
        opens = closes = 0
        while True:
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                return opens, closes
            if not data:
                return opens, closes
            offset = 0
            while offset + _EVENT.size <= len(data):
                wd, mask, _cookie, length = _EVENT.unpack_from(data, offset)
                offset += _EVENT.size + length
                if wd != self._wd:
                    continue
                opens += bool(mask & _IN_OPEN)
                closes += bool(mask & (_IN_CLOSE_WRITE | _IN_CLOSE_NOWRITE))

    def close(self) -> None:
        os.close(self.fd)


class PtyDevice:
    def __init__(self, link_path: str | os.PathLike) -> None:
        self.link_path = Path(link_path)
        self._master = -1
        self._slave = -1
        self._lock = threading.Lock()
        self._watch_lock = threading.Lock()
        self._watch: _OpenWatch | None = None
        self.host_openers = 0
        self.reopen()

    def watch_opens(self) -> None:
        """From now on count the host's opens and closes of the port (`poll_opens`)."""
        with self._watch_lock:
            if self._watch is None:
                self._watch = _OpenWatch()
                if self._slave >= 0:
                    self._watch.watch(os.ttyname(self._slave))

    def poll_opens(self) -> int:
        """Opens of the port by the host since the last call (0 before `watch_opens()`)."""
        if self._watch is None:
            return 0
        with self._watch_lock:
            opens, closes = self._watch.events()
            self.host_openers = max(0, self.host_openers + opens - closes)
            return opens

    @property
    def is_open(self) -> bool:
        return self._master >= 0

    @property
    def slave_name(self) -> str:
        return os.ttyname(self._slave) if self._slave >= 0 else ''

    def reopen(self) -> None:
        """(Re)create the pty pair and point the symlink at it."""
        with self._lock:
            self._close_fds()
            master, slave = os.openpty()
            tty.setraw(slave)
            # Holding our own slave fd keeps the master readable before a driver connects.
            self._master, self._slave = master, slave
            os.set_blocking(master, False)
            if self._watch is not None:
                with self._watch_lock:
                    self._watch.watch(os.ttyname(slave))
                    self.host_openers = 0
            self.link_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.link_path.with_name(self.link_path.name + '.tmp')
            if tmp.is_symlink() or tmp.exists():
                tmp.unlink()
            os.symlink(os.ttyname(slave), tmp)
            os.replace(tmp, self.link_path)

    def close(self) -> None:
        """Make the device disappear: symlink removed, master closed."""
        with self._lock:
            self._close_fds()
            if self.link_path.is_symlink():
                self.link_path.unlink()

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1

    def read(self, timeout_s: float = 0.01, size: int = 4096) -> bytes:
        """Bytes the driver wrote, or b'' after `timeout_s` (also while closed)."""
        fd = self._master
        if fd < 0:
            return b''
        try:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if not ready:
                return b''
            return os.read(fd, size)
        except (OSError, ValueError) as exc:
            if isinstance(exc, OSError) and exc.errno not in (errno.EIO, errno.EBADF,
                                                              errno.EAGAIN):
                raise
            return b''

    def write(self, data: bytes) -> bool:
        """Send bytes to the driver; False while closed or when the driver is not reading."""
        fd = self._master
        if fd < 0:
            return False
        try:
            os.write(fd, data)
            return True
        except (OSError, ValueError):
            return False

