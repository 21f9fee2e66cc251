"""A pseudo-terminal that looks like a device node to a driver.

The emulator holds the master side; the driver opens the slave through a stable symlink
(e.g. /tmp/atrv_sim/rflex -> /dev/pts/7) named in config/sim.yaml, exactly as it would open
/dev/ttyUSB0 on the robot. `close()` makes the device vanish (the driver's reads fail with EIO,
as on a USB unplug) and `reopen()` brings a new one up behind the same path.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import tty
from pathlib import Path


class PtyDevice:
    def __init__(self, link_path: str | os.PathLike) -> None:
        self.link_path = Path(link_path)
        self._master = -1
        self._slave = -1
        self._lock = threading.Lock()
        self.reopen()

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

