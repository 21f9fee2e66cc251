"""Speed ramps and stopping distances in plain numbers, and the drive_away's braking.

The functions are the rules the approach, the drive_away and the planner's predictions of it
(door_estimator.drive_time_s) share; they take numbers, or numpy arrays elementwise where the
planner simulates many candidate drives at once.

In the drive_away the base accelerates at a fixed rate up to a top speed and brakes at the same
rate. Braking starts for the first reason that comes (success, a workspace limit, no kinematic
solution) and stays on; it ends once the base is commanded and measured at rest, or after a
timeout. The stopping margin says how much travel a stop from a speed still takes: the braking
distance plus what the base covers before it answers (our look-ahead and its response time).

Where the drive knows its travel left to the workspace limit, the speed is planned from it
(`approach_speed_mps`): at most the speed that still stops, at the set deceleration and after
the lag, a margin short of the limit. Feeding back the measured room on every tick lands the
base at that margin whatever the lag really is (an overestimated lag only slows the last
centimetres), where a stop triggered once at a fixed stopping distance stops short by the lag's
error. The margin covers the estimate's uncertainty: near an arm stretched out the opening grows
with the square root of the travel left (about 1.4 deg in the last millimetre for the human
door), so a centimetre short costs some 5 deg, and a millimetre past tears the grasp off.
"""

from __future__ import annotations

import math

import numpy as np


def ramp(current, target, max_step):
    """`current` moved toward `target` by at most `max_step`."""
    delta = target - current
    if isinstance(delta, np.ndarray):
        return current + np.clip(delta, -max_step, max_step)
    return current + max(-max_step, min(max_step, delta))


def next_speed_mps(speed_mps, top_speed_mps: float, braking, step_mps: float):
    """The next commanded speed: `step_mps` toward the top speed, or toward zero once braking;
    never below zero."""
    if isinstance(braking, np.ndarray):
        target = np.where(braking, 0.0, top_speed_mps)
        return np.maximum(0.0, ramp(speed_mps, target, step_mps))
    return max(0.0, ramp(speed_mps, 0.0 if braking else top_speed_mps, step_mps))


def stopping_margin_m(speed_mps, accel_mps2: float, lag_s: float):
    """Travel a stop commanded now from `speed_mps` still takes: `lag_s` at that speed before
    the base answers, then braking at `accel_mps2`."""
    return speed_mps * speed_mps / (2.0 * accel_mps2) + speed_mps * lag_s


def stopping_speed_mps(distance_m: float, accel_mps2: float, lag_s: float = 0.0) -> float:
    """The largest speed from which a stop fits within `distance_m` (`stopping_margin_m`'s
    inverse)."""
    r = max(0.0, distance_m)
    return math.sqrt(2.0 * accel_mps2 * r + (accel_mps2 * lag_s) ** 2) - accel_mps2 * lag_s


def approach_speed_mps(room_m: float, accel_mps2: float, lag_s: float, creep_mps: float,
                       settle_s: float = 0.0) -> float:
    """The speed to command with `room_m` of travel left before the stop point: the largest
    from which a stop after `lag_s` at `accel_mps2` still fits (`stopping_speed_mps`), and no
    more than `room_m / settle_s`, so that the last centimetres close as an exponential of time
    constant `settle_s` (a feedback on a measured room that lags by a fair fraction of
    `settle_s` overshoots, and a door swinging on ahead of a base that stops at its full
    deceleration tears the grasp off where the arm stretches out); at least `creep_mps` while
    any room is left (else the last millimetres take ever longer), zero once none is."""
    if room_m <= 0.0:
        return 0.0
    speed = stopping_speed_mps(room_m, accel_mps2, lag_s)
    if settle_s > 0.0:
        speed = min(speed, room_m / settle_s)
    return max(creep_mps, speed)


class Braking:
    def __init__(self, accel_mps2: float, lookahead_s: float, response_time_s: float,
                 settled_speed_mps: float, timeout_s: float, workspace_margin_m: float = 0.0,
                 creep_mps: float = 0.0, settle_s: float = 0.0) -> None:
        self.accel_mps2 = accel_mps2
        self.lookahead_s = lookahead_s
        self.response_time_s = response_time_s
        self.settled_speed_mps = settled_speed_mps
        self.timeout_s = timeout_s
        self.workspace_margin_m = workspace_margin_m
        self.creep_mps = creep_mps
        self.settle_s = settle_s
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
        return stopping_margin_m(speed_mps, self.accel_mps2,
                                 self.lookahead_s + self.response_time_s)

    def approach_speed_mps(self, room_m: float) -> float:
        """The speed limit with `room_m` of travel left to the workspace limit: a stop
        `workspace_margin_m` short of it (`approach_speed_mps`)."""
        return approach_speed_mps(room_m - self.workspace_margin_m, self.accel_mps2,
                                  self.lookahead_s + self.response_time_s, self.creep_mps,
                                  self.settle_s)

    def next_speed_mps(self, speed_mps: float, top_speed_mps: float, dt_s: float,
                       limit_mps: float = math.inf) -> float:
        """The next commanded speed: toward the top speed, or toward zero once braking; never
        above `limit_mps` (`approach_speed_mps`)."""
        return min(limit_mps, next_speed_mps(speed_mps, top_speed_mps, self.active,
                                             self.accel_mps2 * dt_s))

    def at_rest(self, commanded_mps: float, measured_mps: float) -> bool:
        return commanded_mps == 0.0 and abs(measured_mps) <= self.settled_speed_mps

    def timed_out(self, now_s: float) -> bool:
        return self.since_s is not None and now_s - self.since_s > self.timeout_s
