"""Plain-text progress for long work: a line per sweep trial, a bar over analysed bags
(ROS-free, no dependency)."""

from __future__ import annotations

import time


def duration_text(seconds: float) -> str:
    """12 s, 3 min 05 s, 1 h 02 min."""
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f'{seconds:.0f} s'
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f'{minutes} min {secs:02d} s'
    hours, minutes = divmod(minutes, 60)
    return f'{hours} h {minutes:02d} min'


class Progress:
    """n of N with the time elapsed and the time left, estimated from the mean so far."""

    def __init__(self, total: int, clock=time.monotonic) -> None:
        self.total = max(0, int(total))
        self._clock = clock
        self._start = clock()
        self.done = 0

    def step(self) -> None:
        self.done = min(self.total, self.done + 1)

    def elapsed_s(self) -> float:
        return self._clock() - self._start

    def remaining_s(self) -> float | None:
        if not self.done:
            return None
        return self.elapsed_s() / self.done * (self.total - self.done)

    def _times(self) -> str:
        left = self.remaining_s()
        return (f'{duration_text(self.elapsed_s())} elapsed, '
                + ('time left unknown' if left is None else f'about {duration_text(left)} left'))

    def line(self, what: str = 'trial') -> str:
        """'trial 3 of 16, 4 min 10 s elapsed, about 17 min 40 s left': the next one's number."""
        return f'{what} {min(self.done + 1, self.total)} of {self.total}, {self._times()}'

    def bar(self, what: str = 'bags', width: int = 24) -> str:
        """'[#########...............] 3/8 bags, 5 s elapsed, about 8 s left'."""
        filled = int(round(width * self.done / self.total)) if self.total else width
        return (f'[{"#" * filled}{"." * (width - filled)}] {self.done}/{self.total} {what}, '
                f'{self._times()}')
