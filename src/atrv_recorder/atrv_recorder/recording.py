"""When a trial file opens and closes, decided from the behavior's phase stream (ROS-free).

The recorder node feeds phases, service calls and the time in; `TrialControl` answers with
actions ('start', 'stop'). A trial starts when the phase leaves `idle` and ends `tail_s` after
`done`/`aborted` and its result, whichever comes later (the tail keeps the spring-return in the
bag). An abort publishes its result only after its clean-up (release, re-engage: seconds), so
after the terminal phase the file stays open for the result up to `result_wait_s`. A manual
recording (service) ignores phases until it is stopped by the service. `RecorderHealth` is what
the recorder's /diagnostics status says (recording, idle or error).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass

IDLE = 'idle'
TERMINAL_PHASES = frozenset({'done', 'aborted'})
START, STOP = 'start', 'stop'


@dataclass
class TrialControl:
    tail_s: float = 1.0
    follow_phases: bool = True
    result_wait_s: float = 30.0
    recording: bool = False
    manual: bool = False
    stop_due_s: float | None = None
    last_phase: str | None = None
    result_seen: bool = False

    def on_phase(self, phase: str, now_s: float) -> list[str]:
        if not self.follow_phases or self.manual:
            self.last_phase = phase
            return []
        actions: list[str] = []
        previous, self.last_phase = self.last_phase, phase
        if phase in TERMINAL_PHASES:
            if not self.recording and previous is not None and previous not in TERMINAL_PHASES:
                # The phases in between were overwritten in the behaviour's depth-1 latched
                # history (a trial faster than our callbacks): still record the outcome and tail.
                actions.append(self._start())
            if self.recording and self.stop_due_s is None:
                self.stop_due_s = now_s + (self.tail_s if self.result_seen
                                           else max(self.tail_s, self.result_wait_s))
        elif phase == IDLE:
            # back to idle without done/aborted (e.g. the behavior restarted): end the trial
            if self.recording and self.stop_due_s is None:
                self.stop_due_s = now_s + self.tail_s
        elif not self.recording:
            actions.append(self._start())
        elif self.stop_due_s is not None:
            # a new trial began during the previous one's tail: close that file, open a new one
            actions += [self._stop(), self._start()]
        return actions

    def on_result(self, now_s: float) -> list[str]:
        """The behaviour's result arrived: once the trial has ended, keep only the tail."""
        if self.recording and not self.manual:
            self.result_seen = True
            if self.stop_due_s is not None:
                self.stop_due_s = min(self.stop_due_s, now_s + self.tail_s)
        return []

    def on_manual_start(self) -> list[str]:
        actions = [self._stop()] if self.recording else []
        actions.append(self._start())
        self.manual = True
        return actions

    def on_manual_stop(self) -> list[str]:
        return [self._stop()] if self.recording else []

    def poll(self, now_s: float) -> list[str]:
        if self.recording and self.stop_due_s is not None and now_s >= self.stop_due_s:
            return [self._stop()]
        return []

    def _start(self) -> str:
        self.recording = True
        self.manual = False
        self.stop_due_s = None
        self.result_seen = False
        return START

    def _stop(self) -> str:
        self.recording = False
        self.manual = False
        self.stop_due_s = None
        return STOP


def trial_file_name(prefix: str, wall_time_s: float, index: int) -> str:
    """e.g. trial_20250101-120000_003.mcap (local time, sortable; index breaks ties)."""
    stamp = time.strftime('%Y%m%d-%H%M%S', time.localtime(wall_time_s))
    return f'{prefix}_{stamp}_{index:03d}.mcap'


def parse_key_values(items: Iterable[str]) -> dict[str, str]:
    """['door=human', 'gamma_rad=0.5'] -> dict; an item without '=' is an error naming it."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            raise ValueError(f'{item!r} is not key=value')
        out[key.strip()] = value.strip()
    return out


def outcome_metadata(level: int, name: str, message: str,
                     values: Iterable[tuple[str, str]]) -> dict[str, str]:
    """The /door_opening/result status as flat string metadata (its key-values first)."""
    out = {str(k): str(v) for k, v in values}
    out.setdefault('outcome', 'unknown')
    out['status_level'] = str(int(level))
    out['status_name'] = name
    out['status_message'] = message
    return out


# ---- health -----------------------------------------------------------------------------------
RECORDING, ERROR = 'recording', 'error'
LEVEL_OK, LEVEL_ERROR = 0, 2  # diagnostic_msgs/DiagnosticStatus levels


@dataclass(frozen=True)
class RecorderHealth:
    """What the recorder's /diagnostics status says. `error` is the last failure to create,
    write or flush the current file ('' when none): the file then misses data, so the status
    stays ERROR until the next file opens cleanly."""

    file: str = ''
    messages_written: int = 0
    error: str = ''

    @property
    def state(self) -> str:
        return ERROR if self.error else RECORDING if self.file else IDLE

    @property
    def level(self) -> int:
        return LEVEL_ERROR if self.error else LEVEL_OK

    @property
    def message(self) -> str:
        return f'{ERROR}: {self.error}' if self.error else self.state

    def values(self) -> dict[str, object]:
        return {'state': self.state, 'file': self.file,
                'messages_written': self.messages_written, 'last_error': self.error}
