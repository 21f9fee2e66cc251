"""Background loops of an emulator or the physics pacer: named daemon threads, one stop event.

Every device emulator runs its protocol on its own thread(s) and must stop promptly and
idempotently; this is that start/stop once, instead of in each emulator.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class Workers:
    """Start a set of loops once; `stop()` signals `stop_event` and joins them (safe twice)."""

    def __init__(self) -> None:
        self.stop_event = threading.Event()
        self._threads: list[threading.Thread] = []

    @property
    def running(self) -> bool:
        return bool(self._threads)

    def start(self, *loops: tuple[Callable[[], None], str]) -> bool:
        """Start `(target, name)` loops; False (and nothing started) if already running."""
        if self._threads:
            return False
        self.stop_event.clear()
        for target, name in loops:
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return True

    def stop(self, timeout_s: float = 2.0) -> None:
        self.stop_event.set()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=timeout_s)
        self._threads.clear()


class GapMeter:
    """The longest wall-clock gap between a loop's iterations since the last `take()`: a
    thread that was not scheduled (a loaded machine, the GIL) shows here."""

    def __init__(self) -> None:
        self._last: float | None = None
        self._max = 0.0

    def note(self, now_s: float) -> None:
        if self._last is not None:
            self._max = max(self._max, now_s - self._last)
        self._last = now_s

    def take(self) -> float:
        value, self._max = self._max, 0.0
        return value
