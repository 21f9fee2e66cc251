"""Planar odometry (odom -> base_link) from the rFLEX per-axis MOT_SYSTEM_REPORTs.

Each report period the controller sends the translation axis (cumulative distance) and then the
rotation axis (cumulative bearing). A translation step is held until the rotation report of the
same period arrives and is then applied at the mid-point heading. The first report of each axis
(and the first after a rejected one) only sets the reference. A step larger than
`max_jump_m` / `max_jump_rad` (a controller reset, a corrupted report) is rejected and counted:
the reference moves to the new count and the pose does not jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from atrv_base_bridge.codec import AXIS_ROTATION, AXIS_TRANSLATION, MotorReport
from atrv_base_bridge.conversions import RflexScale, wrap_delta_i32


@dataclass(frozen=True)
class OdometryConfig:
    max_jump_m: float = 0.5
    max_jump_rad: float = 0.5
    # 1-sigma error per metre travelled / per radian turned, and twist noise.
    distance_sigma_per_m: float = 0.02
    heading_sigma_per_rad: float = 0.05
    heading_sigma_per_m: float = 0.01
    twist_linear_sigma_mps: float = 0.02
    twist_angular_sigma_radps: float = 0.03


@dataclass(frozen=True)
class OdometryEstimate:
    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    w_radps: float
    pose_covariance: tuple[float, ...]  # 6x6 row-major (x, y, z, roll, pitch, yaw)
    twist_covariance: tuple[float, ...]


_UNUSED = 1e6  # variance of the dimensions a planar robot does not observe


@dataclass
class OdometryStats:
    reports: int = 0
    jumps_rejected: int = 0
    unknown_axis: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class OdometryIntegrator:
    scale: RflexScale = field(default_factory=RflexScale)
    config: OdometryConfig = field(default_factory=OdometryConfig)

    def __post_init__(self) -> None:
        self.stats = OdometryStats()
        self.reset()

    def reset(self, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0) -> None:
        self.x_m, self.y_m, self.yaw_rad = x_m, y_m, yaw_rad
        self.v_mps = 0.0
        self.w_radps = 0.0
        self._var_xy = 0.0
        self._var_yaw = 0.0
        self._ref: dict[int, int] = {}
        self._pending_m = 0.0

    def rebase(self) -> None:
        """Forget the raw references (e.g. after the controller may have restarted)."""
        self._ref.clear()
        self._flush(0.0)

    def update(self, report: MotorReport) -> bool:
        """Apply one report; True if the pose changed (the rotation report closes a period)."""
        self.stats.reports += 1
        if report.axis not in (AXIS_TRANSLATION, AXIS_ROTATION):
            self.stats.unknown_axis += 1
            return False
        prev = self._ref.get(report.axis)
        self._ref[report.axis] = report.position
        if report.axis == AXIS_TRANSLATION:
            self.v_mps = self.scale.distance_m(report.velocity)
            if prev is None:
                return False
            step_m = self.scale.distance_m(wrap_delta_i32(report.position, prev))
            if abs(step_m) > self.config.max_jump_m:
                self.stats.jumps_rejected += 1
                return False
            if self._pending_m:  # two translations in a row: the rotation report was lost
                self._flush(0.0)
            self._pending_m = step_m
            return False
        self.w_radps = self.scale.angle_rad(report.velocity)
        step_rad = 0.0
        if prev is not None:
            step_rad = self.scale.angle_rad(wrap_delta_i32(report.position, prev))
            if abs(step_rad) > self.config.max_jump_rad:
                self.stats.jumps_rejected += 1
                step_rad = 0.0
        self._flush(step_rad)
        return True

    def _flush(self, step_rad: float) -> None:
        step_m, self._pending_m = self._pending_m, 0.0
        heading = self.yaw_rad + 0.5 * step_rad
        self.x_m += step_m * math.cos(heading)
        self.y_m += step_m * math.sin(heading)
        self.yaw_rad = math.atan2(math.sin(self.yaw_rad + step_rad),
                                  math.cos(self.yaw_rad + step_rad))
        cfg = self.config
        self._var_xy += (cfg.distance_sigma_per_m * step_m) ** 2
        self._var_yaw += ((cfg.heading_sigma_per_rad * step_rad) ** 2
                          + (cfg.heading_sigma_per_m * step_m) ** 2)

    def estimate(self) -> OdometryEstimate:
        pose = [0.0] * 36
        for i, var in enumerate((self._var_xy, self._var_xy, _UNUSED, _UNUSED, _UNUSED,
                                 self._var_yaw)):
            pose[i * 7] = var
        twist = [0.0] * 36
        lin = self.config.twist_linear_sigma_mps ** 2
        ang = self.config.twist_angular_sigma_radps ** 2
        for i, var in enumerate((lin, lin, _UNUSED, _UNUSED, _UNUSED, ang)):
            twist[i * 7] = var
        return OdometryEstimate(self.x_m, self.y_m, self.yaw_rad, self.v_mps, self.w_radps,
                                tuple(pose), tuple(twist))
