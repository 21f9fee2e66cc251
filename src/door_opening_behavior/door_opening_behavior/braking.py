"""The drive_away's speed profile and its stop, in plain numbers.

The base accelerates at a fixed rate up to a top speed and brakes at the same rate. Braking
starts for the first reason that comes (success, a workspace limit, no kinematic solution) and
stays on; it ends once the base is commanded and measured at rest, or after a timeout. The
stopping margin says how much travel a stop from a speed still takes: the braking distance plus
what the base covers before it answers (our look-ahead and its response time).
"""

from __future__ import annotations


def _ramp(current: float, target: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, target - current))


class Braking:
    def __init__(self, accel_mps2: float, lookahead_s: float, response_time_s: float,
                 settled_speed_mps: float, timeout_s: float) -> None:
        self.accel_mps2 = accel_mps2
        self.lookahead_s = lookahead_s
        self.response_time_s = response_time_s
        self.settled_speed_mps = settled_speed_mps
        self.timeout_s = timeout_s
        self.since_s: float | None = None
        self.reason = ''

    @property
    def active(self) -> bool:
        return self.since_s is not None

    def begin(self, now_s: float, reason: str) -> None:
        """Start braking; the first reason is the one kept."""
        if self.since_s is None:
            self.since_s = now_s
            self.reason = reason

    def stopping_margin_m(self, speed_mps: float) -> float:
        """Travel a stop commanded now from `speed_mps` still takes."""
        brake_m = speed_mps * speed_mps / (2.0 * self.accel_mps2)
        return brake_m + speed_mps * (self.lookahead_s + self.response_time_s)

    def next_speed_mps(self, speed_mps: float, top_speed_mps: float, dt_s: float) -> float:
        """The next commanded speed: toward the top speed, or toward zero once braking."""
        target = 0.0 if self.active else top_speed_mps
        return max(0.0, _ramp(speed_mps, target, self.accel_mps2 * dt_s))

    def at_rest(self, commanded_mps: float, measured_mps: float) -> bool:
        return commanded_mps == 0.0 and abs(measured_mps) <= self.settled_speed_mps

    def timed_out(self, now_s: float) -> bool:
        return self.since_s is not None and now_s - self.since_s > self.timeout_s
