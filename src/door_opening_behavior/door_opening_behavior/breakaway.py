"""Breakaway detection during the drive_away, in plain numbers.

The door estimate assumes the magnet still holds the handle. Four things say it does not: the
grasp-contact sensor reports no contact; the clutch pins re-lock (the free joints sprang back to
the lock angle); the base's measured travel leaves the travel a first-order base following our
commands would have made (a stall, slip or breakaway); a free joint the driver can still measure
disagrees with the kinematics for several ticks in a row.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from door_opening_behavior.trial_types import known

PINS_RELOCKED = ('breakaway: clutch pins report locked during drive_away '
                 '(the joints sprang back, so the grasp is lost)')


def grasp_lost(grasp_attached: bool | None, where: str) -> str | None:
    """Why the grasp is lost according to the contact sensor (None: held, or no sensor)."""
    if grasp_attached is False:
        return f'grasp lost (breakaway): the grasp sensor reports no contact {where}'
    return None


class ProgressModel:
    """Expected travel of a first-order base (time constant `response_time_s`) following the
    commanded speed, against the measured travel, within a constant plus a fraction of it."""

    def __init__(self, response_time_s: float, tolerance_m: float,
                 tolerance_fraction: float) -> None:
        self.response_time_s = response_time_s
        self.tolerance_m = tolerance_m
        self.tolerance_fraction = tolerance_fraction
        self.model_speed_mps = 0.0
        self.expected_m = 0.0

    def restart(self, travel_m: float, speed_mps: float) -> None:
        """Take up the model from the measured travel and speed (after travel nobody counted)."""
        self.expected_m = travel_m
        self.model_speed_mps = speed_mps

    def update(self, commanded_mps: float, travel_m: float, dt_s: float) -> str | None:
        """Advance the model by one tick; why the measured travel disagrees, if it does."""
        alpha = min(1.0, dt_s / max(self.response_time_s, 1e-6))
        self.model_speed_mps += (commanded_mps - self.model_speed_mps) * alpha
        self.expected_m += self.model_speed_mps * dt_s
        allowed = self.tolerance_m + self.tolerance_fraction * abs(self.expected_m)
        if abs(travel_m - self.expected_m) > allowed:
            return (f'progress mismatch: commanded {self.expected_m:.3f} m, odometry '
                    f'{travel_m:.3f} m (stall, slip or breakaway)')
        return None


class JointAgreement:
    """Measured joint angles against the kinematics' expectation, `samples` ticks in a row."""

    def __init__(self, tolerance_rad: float, samples: int) -> None:
        self.tolerance_rad = tolerance_rad
        self.samples = samples
        self.mismatches = 0

    def update(self, measured_rad: Mapping[str, float],
               expected_rad: Mapping[str, float]) -> str | None:
        """Count this tick (NaN / missing joints are unknown, not wrong); why, once it lasts."""
        for name, expected in expected_rad.items():
            pos = measured_rad.get(name)
            if known(pos) and abs(pos - expected) > self.tolerance_rad:
                self.mismatches += 1
                if self.mismatches >= self.samples:
                    return (f'breakaway: {name} at {math.degrees(pos):.1f} deg, the door '
                            f'kinematics expects {math.degrees(expected):.1f} deg')
                break
        else:
            self.mismatches = 0
        return None


class BreakawayDetector:
    """All four checks, in the order they are trusted: sensor, pins, progress, joints."""

    def __init__(self, progress: ProgressModel, joints: JointAgreement) -> None:
        self.progress = progress
        self.joints = joints

    def check(self, *, grasp_attached: bool | None, clutch_engaged: bool | None,
              travel_m: float, commanded_mps: float, dt_s: float,
              measured_joints_rad: Mapping[str, float] | None,
              expected_joints_rad: Mapping[str, float] | None,
              odometry_current: bool = True) -> str | None:
        """Why the grasp (or the drive) is no longer what the kinematics assumes, if it isn't.

        `odometry_current` False: no odometry from after a stall of this process yet, so
        progress and joints have nothing to be compared with and only the sensors count.
        `expected_joints_rad` None: no kinematic solution here, nothing to compare the joints
        with.
        """
        lost = grasp_lost(grasp_attached, f'{travel_m:.3f} m into the drive')
        if lost:
            return lost
        if clutch_engaged is True:
            return PINS_RELOCKED
        if not odometry_current:
            return None
        mismatch = self.progress.update(commanded_mps, travel_m, dt_s)
        if mismatch:
            return mismatch
        if expected_joints_rad is not None and measured_joints_rad:
            return self.joints.update(measured_joints_rad, expected_joints_rad)
        return None
