"""Whether door_opener is alive while a trial needs it, and when to latch the e-stop (ROS-free).

door_opener publishes a `door_opener` status on /diagnostics at 2 Hz and its phase, latched,
on /door_opening/phase. A trial is active from a phase outside idle/done/aborted until the
phase is idle or done again; an abort stays active until its result arrives (the clean-up,
release and re-engage, runs in 'aborted'). Anything door_opener publishes shows it alive. When
a trial is active and door_opener has not been heard for `liveness_timeout_s`, `poll` trips
once: the node latches /e_stop and reports "door_opener lost in phase X; e-stop latched".
The trip stands until the e-stop is released.

A gap in our own polls longer than half the timeout is our process stalling, not door_opener
going quiet: door_opener then gets the full timeout afresh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from atrv_common.params import ParamSpec

IDLE, DONE, ABORTED = 'idle', 'done', 'aborted'
QUIET_PHASES = frozenset({IDLE, DONE})
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
# door_opener's status period; the timeout must outlast it with margin
BEHAVIOR_STATUS_PERIOD_S = 0.5

PARAMS = [
    ParamSpec('liveness_timeout_s', 'double', 1.0,
              "door_opener silent this long in an active trial latches /e_stop (its status "
              f"comes every {BEHAVIOR_STATUS_PERIOD_S} s)",
              min=BEHAVIOR_STATUS_PERIOD_S + 0.1, max=30.0),
    ParamSpec('poll_period_s', 'double', 0.1, 'how often liveness is checked',
              min=0.01, max=0.25),
    ParamSpec('diagnostics_period_s', 'double', 1.0, 'period of the /diagnostics status',
              min=0.1, max=10.0),
]


@dataclass(frozen=True)
class Trip:
    phase: str
    silent_s: float

    @property
    def message(self) -> str:
        return f'door_opener lost in phase {self.phase}; e-stop latched'


class BehaviorWatch:
    def __init__(self, liveness_timeout_s: float) -> None:
        if not liveness_timeout_s > 0.0:
            raise ValueError(f'liveness_timeout_s {liveness_timeout_s} must be > 0')
        self.liveness_timeout_s = liveness_timeout_s
        self.phase: str | None = None
        self.last_heard_s: float | None = None
        self.awaiting_result = False
        self.trip: Trip | None = None
        self.trips = 0
        self.e_stop_latched: bool | None = None
        self._last_poll_s: float | None = None

    @property
    def trial_active(self) -> bool:
        if self.phase is None or self.phase in QUIET_PHASES:
            return False
        return self.phase != ABORTED or self.awaiting_result

    # -- what door_opener and the e-stop say --------------------------------------------------
    def on_phase(self, phase: str, now_s: float) -> None:
        was_active = self.trial_active
        if phase == ABORTED and self.phase != ABORTED:
            # an abort we saw start: active until its result; one only latched to us is over
            self.awaiting_result = was_active
        self.phase = phase
        self.last_heard_s = now_s

    def on_status(self, phase: str, now_s: float) -> None:
        """door_opener's /diagnostics status (its 'phase' value)."""
        if phase and phase != self.phase:
            self.on_phase(phase, now_s)
        self.last_heard_s = now_s

    def on_result(self, now_s: float) -> None:
        self.awaiting_result = False
        self.last_heard_s = now_s

    def on_e_stop(self, latched: bool) -> None:
        self.e_stop_latched = latched
        if not latched:
            self.trip = None

    # -- the decision -------------------------------------------------------------------------
    def silent_s(self, now_s: float) -> float:
        return math.inf if self.last_heard_s is None else now_s - self.last_heard_s

    def poll(self, now_s: float) -> Trip | None:
        """A new trip (once), or None."""
        previous, self._last_poll_s = self._last_poll_s, now_s
        if previous is not None and now_s - previous > self.liveness_timeout_s / 2:
            if self.last_heard_s is not None:
                self.last_heard_s = now_s
            return None
        if self.trip is not None or not self.trial_active:
            return None
        silent = self.silent_s(now_s)
        if silent <= self.liveness_timeout_s:
            return None
        self.trip = Trip(self.phase or '?', silent)
        self.trips += 1
        return self.trip

    def report(self, now_s: float) -> tuple[int, str, dict[str, object]]:
        """(level, message, values) of the watchdog's /diagnostics status."""
        silent = self.silent_s(now_s)
        values: dict[str, object] = {
            'phase': self.phase or '', 'trial_active': self.trial_active,
            'door_opener_silent_s': 'never heard' if math.isinf(silent) else f'{silent:.2f}',
            'liveness_timeout_s': self.liveness_timeout_s, 'tripped': self.trip is not None,
            'lost_in_phase': self.trip.phase if self.trip else '', 'trips': self.trips,
            'e_stop': 'unknown' if self.e_stop_latched is None else self.e_stop_latched}
        if self.trip is not None:
            return LEVEL_ERROR, self.trip.message, values
        if self.last_heard_s is None:
            return LEVEL_WARN, 'door_opener not heard yet', values
        if silent > self.liveness_timeout_s:
            return LEVEL_WARN, f'door_opener silent {silent:.1f} s (no trial active)', values
        return LEVEL_OK, f'watching door_opener (phase {self.phase})', values
