"""Which velocity command drives the base: e-stop > teleop > autonomy > nothing (zero).

Pure logic with time passed in (seconds on any monotonic clock), so every rule is unit-testable:
- teleop always wins while fresh, and autonomy stays locked out for `teleop_hold_s` after the
  last teleop message (an operator who lets go of the stick must not hand the robot straight
  back to a planner that may be wrong);
- each source has its own timeout; a stale source counts as absent;
- e-stop latches until explicitly released, and a release forgets commands that arrived before
  it, so nothing resumes on an old message;
- NaN/inf commands are rejected and counted; finite ones are clamped to velocity limits, and
  the output's rate of change to acceleration limits (a stop because of e-stop or timeout is
  immediate: the controller's own ramp then brakes the wheels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TELEOP, AUTONOMY, NONE, E_STOP = 'teleop', 'autonomy', 'none', 'e_stop'
SOURCES = (TELEOP, AUTONOMY)


@dataclass(frozen=True)
class MuxConfig:
    max_speed_mps: float = 0.5
    max_turn_radps: float = 1.0
    max_accel_mps2: float = 0.7
    max_turn_accel_radps2: float = 2.6
    cmd_timeout_s: float = 0.25
    teleop_timeout_s: float = 0.25
    teleop_hold_s: float = 2.0


@dataclass(frozen=True)
class MuxOutput:
    source: str
    v_mps: float
    w_radps: float


@dataclass
class MuxStats:
    accepted: int = 0
    rejected_non_finite: int = 0
    clamped: int = 0
    e_stops: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class CommandMux:
    def __init__(self, config: MuxConfig) -> None:
        self.config = config
        self.stats = MuxStats()
        self._latest: dict[str, tuple[float, float, float]] = {}  # source -> (t, v, w)
        self._last_teleop_s = -math.inf
        self._e_stop = False
        self._out = MuxOutput(NONE, 0.0, 0.0)
        self._out_time_s: float | None = None

    @property
    def e_stopped(self) -> bool:
        return self._e_stop

    def offer(self, source: str, v_mps: float, w_radps: float, now_s: float) -> bool:
        """Record a command from `source`; False (and counted) if it is not finite."""
        if source not in SOURCES:
            raise ValueError(f'unknown command source {source!r}')
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            self.stats.rejected_non_finite += 1
            return False
        cfg = self.config
        v, w = _clamp(v_mps, cfg.max_speed_mps), _clamp(w_radps, cfg.max_turn_radps)
        if (v, w) != (v_mps, w_radps):
            self.stats.clamped += 1
        self.stats.accepted += 1
        self._latest[source] = (now_s, v, w)
        if source == TELEOP:
            self._last_teleop_s = now_s
        return True

    def set_e_stop(self, active: bool) -> None:
        if active and not self._e_stop:
            self.stats.e_stops += 1
        if not active and self._e_stop:
            self._latest.clear()  # only commands sent after the release may drive
        self._e_stop = active

    def _fresh(self, source: str, now_s: float) -> tuple[float, float] | None:
        entry = self._latest.get(source)
        if entry is None:
            return None
        timeout = self.config.teleop_timeout_s if source == TELEOP else self.config.cmd_timeout_s
        t, v, w = entry
        if now_s - t > timeout:
            return None
        return v, w

    def select(self, now_s: float) -> tuple[str, float, float]:
        """The winning source and its (limited) command, before acceleration limiting."""
        if self._e_stop:
            return E_STOP, 0.0, 0.0
        teleop = self._fresh(TELEOP, now_s)
        if teleop is not None:
            return TELEOP, *teleop
        autonomy = self._fresh(AUTONOMY, now_s)
        if autonomy is not None and now_s - self._last_teleop_s >= self.config.teleop_hold_s:
            return AUTONOMY, *autonomy
        return NONE, 0.0, 0.0

    def output(self, now_s: float) -> MuxOutput:
        """The set point to send now; call it at every control tick (it integrates the ramp)."""
        source, v, w = self.select(now_s)
        prev, prev_t = self._out, self._out_time_s
        if source in SOURCES and prev_t is not None:
            dt = max(0.0, now_s - prev_t)
            cfg = self.config
            v = prev.v_mps + _clamp(v - prev.v_mps, cfg.max_accel_mps2 * dt)
            w = prev.w_radps + _clamp(w - prev.w_radps, cfg.max_turn_accel_radps2 * dt)
        self._out = MuxOutput(source, v, w)
        self._out_time_s = now_s
        return self._out

    def stop(self, now_s: float) -> MuxOutput:
        """Forget every command (deactivate, shutdown): the next output is zero."""
        self._latest.clear()
        self._out = MuxOutput(NONE, 0.0, 0.0)
        self._out_time_s = now_s
        return self._out
