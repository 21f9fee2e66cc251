"""Planar kinematics of the compliant-arm door opener (the paper's Section II.A), ROS-free.

The chain runs hinge -> knob (k) -> hand (h) -> arm (a) -> platform point (the theta4 axis, the
PR 90 on the base). theta2 = 0 (no slip in the grasp). Door frame: origin on the hinge axis, X
along the closed door toward the handle, Y toward the pull side (the robot), Z up; theta1 > 0
swings the door toward the robot. The platform orientation phi = theta1 + theta3 + theta4 is
measured from +Y, positive toward the hinge; while the base drives straight at path angle gamma
the platform keeps phi = gamma and moves along (-sin gamma, cos gamma).

Derivation used here (our own; it agrees with eqs. 4-8):
- wrist (theta3 axis) w = r1 (cos(theta1 + beta), sin(theta1 + beta)), r1 = |(d, k + h)|,
  beta = atan2(k + h, d); platform p = w + a e, e = (-sin theta13, cos theta13).
- IK by the law of cosines: alpha = angle(w, p) at the hinge,
  cos alpha = (r1^2 + r2^2 - a^2) / (2 r1 r2), theta1 = atan2(p) - beta - sigma alpha. The branch
  sigma = sign(cross(w, p - w)) = sign(cos(theta3 - beta)) only changes on the annulus boundary
  |r1 - a| <= r2 <= r1 + a, so continuity fixes it from the start pose.
- Along a straight drive: d theta1 / ds = cos(theta4) / (r1 cos(theta3 - beta)): the door opens
  while the arm makes less than 90 deg with the drive direction and peaks when theta4 = +-90 deg.
  At the peak the circle of radius a around the wrist is tangent to the drive line, so the
  largest opening is the first theta > 0 where the wrist's distance to the line reaches a:
  r1 cos(theta + beta - gamma) - n.p0 = +-a, n = (cos gamma, sin gamma). Closed form, no sampling.
- Where the line leaves the annulus (arm stretched or folded) is a quadratic in the travel.

The drawer (d = infinity) is its own model: the handle slides along +Y, its frame's origin is on
the slide line at the closed drawer front; opening is in metres. All angles in radians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from atrv_common.profiles import (
    DRAWER,
    ObjectProfile,
    RobotGeometry,
    load_objects,
    load_robot_geometry,
)

# Why a straight-line prediction ends (Prediction.limit). Documented, stable strings.
LIMIT_ARM_STRETCHED = 'arm_stretched'  # platform reached r1 + a (or |x| = a for a drawer)
LIMIT_ARM_FOLDED = 'arm_folded'        # platform reached |r1 - a|: arm folded back on the hand
LIMIT_CLOSING = 'closing'              # driving on would close the object: at the start (travel
#                                        0, e.g. gamma toward the hinge) or past the peak, where
#                                        theta4 reached +-90 deg (arm square to the drive line)
LIMIT_DOOR_STOP = 'door_stop'          # the door reached its stop angle
LIMIT_DRAWER_END = 'drawer_end'        # the drawer reached the end of its travel
LIMITS = (LIMIT_ARM_STRETCHED, LIMIT_ARM_FOLDED, LIMIT_CLOSING, LIMIT_DOOR_STOP,
          LIMIT_DRAWER_END)

_EPS = 1e-12
_BRANCH_TOL = 1e-9           # |cos(theta3 - beta)| below this: start on the annulus boundary
_TWO_PI = 2.0 * math.pi

@dataclass(frozen=True)
class ArmGeometry:
    """Link lengths of the arm: a = theta4 axis to theta3 axis, h = theta3 axis to the grasp."""

    arm_m: float
    hand_m: float

    def __post_init__(self) -> None:
        for name in ('arm_m', 'hand_m'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a positive finite length, got {value}')


@dataclass(frozen=True)
class Prediction:
    """Outcome of a straight drive from (theta3_0, gamma).

    max_opening is rad for a door, m for a drawer; travel_m is the drive distance at which it is
    reached (the prediction ends there, for the reason `limit`). success_travel_m is the distance
    to the success threshold (nan when not reached).
    """

    max_opening: float
    travel_m: float
    limit: str
    success: bool
    success_travel_m: float
    threshold: float
    theta3_0_rad: float
    gamma_rad: float
    end_joints: tuple[float, float, float] = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class StraightArrays:
    """Vectorised straight-drive predictions over arrays of (theta3_0, gamma)."""

    theta3_0_rad: np.ndarray
    gamma_rad: np.ndarray
    max_opening: np.ndarray
    travel_m: np.ndarray
    limit_index: np.ndarray      # index into LIMITS
    success: np.ndarray
    success_travel_m: np.ndarray
    threshold: float

    def limits(self) -> np.ndarray:
        return np.asarray(LIMITS, dtype=object)[self.limit_index]


def _wrap(angle: Any, low: float = -math.pi) -> Any:
    """Wrap into [low, low + 2 pi) (floats stay floats, arrays stay arrays)."""
    return (angle - low) % _TWO_PI + low


def _as_arrays(*values: Any) -> list[np.ndarray]:
    """Broadcast float arrays; NaN/inf are rejected (a prediction of garbage is not a number)."""
    arrays = np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in values])
    out = [np.array(a, dtype=float) for a in arrays]
    if not all(np.all(np.isfinite(a)) for a in out):
        raise ValueError('kinematics inputs must be finite numbers')
    return out


class DoorModel:
    """DoorKinematics of a hinged door of radius d (hinge to handle root) and knob k.

    stop_angle_rad caps the opening (the hinge stop; pi: none); success_rad is the success
    threshold (`success_threshold` of a profile, or `door_success_angle`).
    """

    kind = 'door'

    def __init__(self, radius_m: float, knob_m: float, arm: ArmGeometry, success_rad: float,
                 stop_angle_rad: float = math.pi) -> None:
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            raise ValueError(f'radius_m must be positive and finite, got {radius_m}')
        if not (math.isfinite(knob_m) and knob_m >= 0.0):
            raise ValueError(f'knob_m must be >= 0 and finite, got {knob_m}')
        if not (0.0 < stop_angle_rad <= math.pi):
            raise ValueError(f'stop_angle_rad must be in (0, pi], got {stop_angle_rad}')
        self.radius_m = float(radius_m)
        self.knob_m = float(knob_m)
        self.arm = arm
        self.stop_angle_rad = float(stop_angle_rad)
        self.success_rad = float(success_rad)
        reach = self.knob_m + self.arm.hand_m
        self.r1_m = math.hypot(self.radius_m, reach)
        self.beta_rad = math.atan2(reach, self.radius_m)
        self.outer_m = self.r1_m + self.arm.arm_m
        self.inner_m = abs(self.r1_m - self.arm.arm_m)

    def __repr__(self) -> str:
        return (f'DoorModel(radius_m={self.radius_m}, knob_m={self.knob_m}, arm={self.arm}, '
                f'stop_angle_rad={self.stop_angle_rad:.4f})')

    # ---- the chain -------------------------------------------------------------------------
    def wrist(self, theta1: float) -> tuple[float, float]:
        """Position of the theta3 axis (hand/arm joint) at door angle theta1."""
        ang = theta1 + self.beta_rad
        return self.r1_m * math.cos(ang), self.r1_m * math.sin(ang)

    def forward(self, theta1: float, theta3: float, theta4: float) -> tuple[float, float, float]:
        """Eq. 4 with theta2 = 0: platform point (x, y) and orientation phi in the door frame."""
        d, reach, a = self.radius_m, self.knob_m + self.arm.hand_m, self.arm.arm_m
        t13 = theta1 + theta3
        x = d * math.cos(theta1) - reach * math.sin(theta1) - a * math.sin(t13)
        y = d * math.sin(theta1) + reach * math.cos(theta1) + a * math.cos(t13)
        return x, y, theta1 + theta3 + theta4

    def _ik_branch(self, x: float, y: float, phi: float,
                   sigma: float) -> tuple[float, float, float] | None:
        r2 = math.hypot(x, y)
        if r2 < _EPS:
            return None
        a = self.arm.arm_m
        cos_alpha = (self.r1_m ** 2 + r2 ** 2 - a ** 2) / (2.0 * self.r1_m * r2)
        if abs(cos_alpha) > 1.0 + 1e-9:
            return None
        alpha = math.acos(max(-1.0, min(1.0, cos_alpha)))
        theta1 = _wrap(math.atan2(y, x) - self.beta_rad - sigma * alpha, -math.pi / 2)
        wx, wy = self.wrist(theta1)
        t13 = math.atan2(-(x - wx), y - wy)
        theta3 = _wrap(t13 - theta1)
        theta4 = _wrap(phi - t13)
        return theta1, theta3, theta4

    def inverse(self, x_m: float, y_m: float, phi_rad: float,
                near: tuple[float, float] | None = None) -> tuple[float, float, float] | None:
        """Eqs. 5-8: joint angles placing the platform at (x, y, phi), or None if unreachable.

        Of the two mirrored solutions the one nearest `near` = (theta1, theta3) is returned
        (continuity); without `near`, the one nearest the shut door (theta1 = 0).
        """
        if not all(map(math.isfinite, (x_m, y_m, phi_rad))):
            return None
        sols = [s for s in (self._ik_branch(x_m, y_m, phi_rad, sg) for sg in (1.0, -1.0))
                if s is not None]
        if not sols:
            return None
        ref1, ref3 = (near[0], near[1]) if near is not None else (0.0, None)

        def dist(sol: tuple[float, float, float]) -> float:
            d1 = abs(_wrap(sol[0] - ref1))
            d3 = 0.0 if ref3 is None else abs(_wrap(sol[1] - ref3))
            return d1 + d3
        return min(sols, key=dist)

    def start_pose(self, theta3_0: float, gamma: float) -> tuple[float, float, float]:
        """Platform pose at the grasp with the door shut (theta1 = 0, theta4 = gamma - theta3)."""
        return self.forward(0.0, theta3_0, gamma - theta3_0)

    def workspace_margin_m(self, x_m: float, y_m: float) -> float:
        """Distance of the platform point inside the annulus the arm reaches (< 0: outside)."""
        r2 = math.hypot(x_m, y_m)
        return min(self.outer_m - r2, r2 - self.inner_m)

    # ---- straight drive ----------------------------------------------------------------------
    def straight_arrays(self, theta3_0: Any, gamma: Any) -> StraightArrays:
        """Closed-form straight-drive predictions for arrays of start poses (broadcast)."""
        t3, g = _as_arrays(theta3_0, gamma)
        res = _door_straight(self, t3, g)
        return StraightArrays(t3, g, res['max'], res['travel'], res['limit'], res['success'],
                              res['success_travel'], self.success_rad)

    def straight_from(self, theta1: Any, theta3: Any, heading: Any) -> StraightArrays:
        """Straight-drive predictions from a mid-drive state (door at theta1, wrist theta3) with
        the platform heading `heading`: what the course corrector re-plans with."""
        t1, t3, g = _as_arrays(theta1, theta3, heading)
        res = _door_straight(self, t3, g, t1)
        return StraightArrays(t3, g, res['max'], res['travel'], res['limit'], res['success'],
                              res['success_travel'], self.success_rad)

    def predict_straight(self, theta3_0: float, gamma: float) -> Prediction:
        """Largest opening while driving straight at gamma from the grasp at theta3_0."""
        arr = self.straight_arrays(theta3_0, gamma)
        travel = float(arr.travel_m)
        joints = self.opening_after(theta3_0, gamma, travel)
        return Prediction(float(arr.max_opening), travel, LIMITS[int(arr.limit_index)],
                          bool(arr.success), float(arr.success_travel_m), self.success_rad,
                          float(theta3_0), float(gamma),
                          joints if joints is not None else (math.nan,) * 3)

    def opening_after(self, theta3_0: float, gamma: float,
                      travel_m: float) -> tuple[float, float, float] | None:
        """Joints after driving travel_m straight, or None once the chain has failed.

        Valid from the start until the platform leaves the annulus, the door hits its stop, or
        (past the peak) the door would be pulled back shut against its frame.
        """
        if not (math.isfinite(travel_m) and travel_m >= 0.0):
            return None
        t3, g, s = _as_arrays(theta3_0, gamma, travel_m)
        res = _door_straight(self, t3, g, need_valid=True)
        if s > res['valid'] + 1e-12:
            return None
        theta1 = float(_door_theta1(self, res['p0x'], res['p0y'], g, res['sigma'], s))
        if theta1 < -1e-9 or theta1 > self.stop_angle_rad + 1e-9:
            return None
        x, y, _ = self.start_pose(float(t3), float(g))
        px, py = x - float(s) * math.sin(float(g)), y + float(s) * math.cos(float(g))
        wx, wy = self.wrist(theta1)
        t13 = math.atan2(-(px - wx), py - wy)
        return max(theta1, 0.0), float(_wrap(t13 - theta1)), float(_wrap(float(g) - t13))

def door_success_angle(radius_m: float, clearance_m: float) -> float:
    """Eq. 9: door angle giving a projected opening of clearance_m; 90 deg if d <= clearance."""
    if radius_m <= clearance_m:
        return math.pi / 2
    return math.acos((radius_m - clearance_m) / radius_m)


def _door_p0(door: DoorModel, t1: np.ndarray, t3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Platform point (eq. 4) for door angle t1 and wrist angle t3, vectorised."""
    reach, a = door.knob_m + door.arm.hand_m, door.arm.arm_m
    c1, s1 = np.cos(t1), np.sin(t1)
    return (door.radius_m * c1 - reach * s1 - a * np.sin(t1 + t3),
            door.radius_m * s1 + reach * c1 + a * np.cos(t1 + t3))


def _door_theta1(door: DoorModel, p0x: np.ndarray, p0y: np.ndarray, g: np.ndarray,
                 sigma: np.ndarray, s: np.ndarray) -> np.ndarray:
    """theta1 on branch sigma after travel s from p0 (closed-form IK of the platform point)."""
    a, r1 = door.arm.arm_m, door.r1_m
    px = p0x - s * np.sin(g)
    py = p0y + s * np.cos(g)
    r2 = np.maximum(np.hypot(px, py), _EPS)
    cos_alpha = np.clip((r1 * r1 + r2 * r2 - a * a) / (2.0 * r1 * r2), -1.0, 1.0)
    theta1 = np.arctan2(py, px) - door.beta_rad - sigma * np.arccos(cos_alpha)
    return (theta1 + math.pi / 2) % _TWO_PI - math.pi / 2


def _door_travel_to(door: DoorModel, p0x: np.ndarray, p0y: np.ndarray, g: np.ndarray,
                    sigma: np.ndarray, target: np.ndarray, lo: Any, hi: Any) -> np.ndarray:
    """First travel in [lo, hi] where theta1 == target on branch sigma (circle-line cut), or nan.

    The platform is at distance a from the wrist w(target): the line p0 + s u cuts that circle
    at s = u.(w - p0) -+ sqrt(a^2 - (n.(w - p0))^2); the cut on our branch is the one.
    """
    a, r1 = door.arm.arm_m, door.r1_m
    sg, cg = np.sin(g), np.cos(g)
    wx = r1 * np.cos(target + door.beta_rad)
    wy = r1 * np.sin(target + door.beta_rad)
    dx, dy = wx - p0x, wy - p0y
    along = -sg * dx + cg * dy            # u . (w - p0)
    across = cg * dx + sg * dy            # n . (w - p0)
    gap = a * a - across * across
    half = np.sqrt(np.maximum(gap, 0.0))
    best = np.full(np.shape(p0x), np.nan)
    for cand in (along + half, along - half):   # later first, so the earlier one wins
        cand = np.where(np.abs(cand - lo) < 1e-12, lo, cand)
        th = _door_theta1(door, p0x, p0y, g, sigma, np.maximum(cand, lo))
        ok = ((cand >= lo - 1e-9) & (cand <= hi + 1e-9) & (gap >= -1e-9)
              & (np.abs(_wrap(th - target)) < 1e-6))
        best = np.where(ok & ~(best < cand), np.maximum(cand, lo), best)
    return best


def _door_straight(door: DoorModel, t3: np.ndarray, g: np.ndarray,
                   t1: np.ndarray | None = None, need_valid: bool = False
                   ) -> dict[str, np.ndarray]:
    """The closed-form straight-drive analysis (see the module docstring).

    Starts from door angle t1 (default: shut) and wrist angle t3 with the platform heading g.
    """
    a, r1, beta = door.arm.arm_m, door.r1_m, door.beta_rad
    t1 = np.zeros(t3.shape) if t1 is None else t1
    sg, cg = np.sin(g), np.cos(g)
    p0x, p0y = _door_p0(door, t1, t3)
    theta4_0 = g - t1 - t3
    cos_branch = np.cos(t3 - beta)
    singular = np.abs(cos_branch) < _BRANCH_TOL
    # On the boundary both branches meet; the door cannot close, so it takes the opening one.
    sigma = np.where(singular, -1.0, np.sign(cos_branch))
    # Leaving the annulus: |p0 + s u|^2 = R^2.
    b = -sg * p0x + cg * p0y                      # p0 . u
    rr0 = p0x * p0x + p0y * p0y
    disc_out = np.maximum(b * b + door.outer_m ** 2 - rr0, 0.0)
    s_out = np.maximum(-b + np.sqrt(disc_out), 0.0)
    disc_in = b * b - (rr0 - door.inner_m ** 2)
    s_in = np.where((disc_in >= 0.0) & (b < 0.0),
                    np.maximum(-b - np.sqrt(np.maximum(disc_in, 0.0)), 0.0), np.inf)
    s_exit = np.minimum(s_out, s_in)
    exit_limit = np.where(s_in < s_out, LIMITS.index(LIMIT_ARM_FOLDED),
                          LIMITS.index(LIMIT_ARM_STRETCHED))
    # Peak: first theta > t1 where the wrist is a from the drive line (tangency).
    c = cg * p0x + sg * p0y                       # n . p0
    peak = np.full(t3.shape, np.inf)
    for offset in (a, -a):
        m = (c + offset) / r1
        real = np.abs(m) <= 1.0
        acm = np.arccos(np.clip(m, -1.0, 1.0))
        for sign in (1.0, -1.0):
            ahead = (sign * acm - beta + g - t1) % _TWO_PI
            ahead = np.where(ahead < 1e-9, ahead + _TWO_PI, ahead)
            peak = np.where(real & (t1 + ahead < peak), t1 + ahead, peak)
    peak_f = np.where(np.isfinite(peak), peak, 0.0)
    s_peak = -sg * (r1 * np.cos(peak_f + beta) - p0x) + cg * (r1 * np.sin(peak_f + beta) - p0y)
    # The tangency is reached only if it lies ahead (s >= 0) and on our branch; otherwise theta1
    # stays below it and rises monotonically until the arm leaves its workspace.
    on_branch = np.abs(_wrap(_door_theta1(door, p0x, p0y, g, sigma, np.clip(s_peak, 0.0, 1e3))
                             - peak_f)) < 1e-6
    s_peak = np.where(np.isfinite(peak) & (s_peak >= -1e-9) & on_branch,
                      np.maximum(s_peak, 0.0), np.inf)
    # The door closes from the start when d theta1/ds < 0 there.
    closing = (~singular & (sigma * np.cos(theta4_0) < -1e-12))
    exit_now = s_exit <= 1e-12
    # Largest opening: at the peak, or where the arm leaves its workspace, capped by the stop.
    peak_first = s_peak <= s_exit
    theta_exit = _door_theta1(door, p0x, p0y, g, sigma,
                              np.where(np.isfinite(s_exit), s_exit, 0.0))
    max_open = np.where(peak_first, peak, np.maximum(theta_exit, t1))
    travel = np.where(peak_first, s_peak, s_exit)
    limit = np.where(peak_first, LIMITS.index(LIMIT_CLOSING), exit_limit)
    stop = max_open >= door.stop_angle_rad
    if np.any(stop):
        s_stop = _door_travel_to(door, p0x, p0y, g, sigma,
                                 np.full(t3.shape, door.stop_angle_rad), 0.0, travel)
        s_stop = np.where(np.isnan(s_stop), np.where(t1 >= door.stop_angle_rad, 0.0, travel),
                          s_stop)
        travel = np.where(stop, s_stop, travel)
        max_open = np.where(stop, door.stop_angle_rad, max_open)
        limit = np.where(stop, LIMITS.index(LIMIT_DOOR_STOP), limit)
    nothing = (closing | exit_now) & ~(stop & (travel <= 0.0))
    max_open = np.where(nothing, t1, max_open)
    travel = np.where(nothing, 0.0, travel)
    limit = np.where(nothing, np.where(exit_now, exit_limit, LIMITS.index(LIMIT_CLOSING)), limit)
    # Where the kinematic chain stays valid (opening_after): up to the exit, the stop, or the
    # re-closing after the peak (the door pulled back shut against its frame).
    if need_valid and np.any(np.isfinite(s_peak) & ~stop):
        reclose = _door_travel_to(door, p0x, p0y, g, sigma, np.zeros(t3.shape),
                                  np.where(np.isfinite(s_peak), s_peak, 0.0), s_exit)
        reclose = np.where(np.isfinite(s_peak) & ~np.isnan(reclose), reclose, np.inf)
    else:
        reclose = np.full(t3.shape, np.inf)
    valid = np.where(stop, travel, np.minimum(s_exit, reclose))
    valid = np.where(nothing, 0.0, valid)
    success = max_open >= door.success_rad - 1e-12
    success_travel = np.full(t3.shape, np.nan)
    if np.any(success):
        st = _door_travel_to(door, p0x, p0y, g, sigma, np.full(t3.shape, door.success_rad),
                             0.0, travel)
        st = np.where(t1 >= door.success_rad - 1e-12, 0.0, st)
        success_travel = np.where(success, st, np.nan)
    return {'max': max_open, 'travel': travel, 'limit': limit.astype(int), 'sigma': sigma,
            'success': success, 'success_travel': success_travel, 'end': travel,
            'valid': valid, 'p0x': p0x, 'p0y': p0y}


class DrawerModel:
    """A drawer (d = infinity): the handle slides along +Y by the opening (m), up to travel_m.

    Frame: origin on the slide line at the closed drawer front, Y = pull direction; the knob tip
    sits at (0, k + opening), the wrist at (0, k + h + opening).
    """

    kind = 'drawer'

    def __init__(self, travel_m: float, knob_m: float, arm: ArmGeometry,
                 success_m: float) -> None:
        if not (math.isfinite(travel_m) and travel_m > 0.0):
            raise ValueError(f'travel_m must be positive and finite, got {travel_m}')
        if not (math.isfinite(knob_m) and knob_m >= 0.0):
            raise ValueError(f'knob_m must be >= 0 and finite, got {knob_m}')
        self.travel_m = float(travel_m)
        self.knob_m = float(knob_m)
        self.arm = arm
        self.success_m = float(success_m)

    def __repr__(self) -> str:
        return f'DrawerModel(travel_m={self.travel_m}, knob_m={self.knob_m}, arm={self.arm})'

    @property
    def success_rad(self) -> float:  # uniform name used by generic code: the threshold
        return self.success_m

    @success_rad.setter
    def success_rad(self, value: float) -> None:
        self.success_m = float(value)

    def forward(self, opening_m: float, theta3: float,
                theta4: float) -> tuple[float, float, float]:
        a = self.arm.arm_m
        return (-a * math.sin(theta3),
                self.knob_m + self.arm.hand_m + opening_m + a * math.cos(theta3),
                theta3 + theta4)

    def inverse(self, x_m: float, y_m: float, phi_rad: float,
                near: tuple[float, float] | None = None) -> tuple[float, float, float] | None:
        """(opening_m, theta3, theta4) for the platform pose; branch nearest `near`."""
        if not all(map(math.isfinite, (x_m, y_m, phi_rad))):
            return None
        a = self.arm.arm_m
        if abs(x_m) > a * (1.0 + 1e-9):
            return None
        base = math.asin(max(-1.0, min(1.0, -x_m / a)))
        sols = []
        for theta3 in (base, math.pi - base):
            theta3 = _wrap(theta3)
            opening = y_m - self.knob_m - self.arm.hand_m - a * math.cos(theta3)
            sols.append((opening, theta3, _wrap(phi_rad - theta3)))
        ref0, ref3 = (near[0], near[1]) if near is not None else (0.0, None)

        def dist(sol: tuple[float, float, float]) -> float:
            return abs(sol[0] - ref0) + (0.0 if ref3 is None else abs(_wrap(sol[1] - ref3)))
        return min(sols, key=dist)

    def start_pose(self, theta3_0: float, gamma: float) -> tuple[float, float, float]:
        return self.forward(0.0, theta3_0, gamma - theta3_0)

    def workspace_margin_m(self, x_m: float, y_m: float) -> float:
        """How far the platform may move sideways before the arm is square to the slide."""
        return self.arm.arm_m - abs(x_m)

    def straight_arrays(self, theta3_0: Any, gamma: Any) -> StraightArrays:
        t3, g = _as_arrays(theta3_0, gamma)
        res = _drawer_straight(self, t3, g)
        return StraightArrays(t3, g, res['max'], res['travel'], res['limit'], res['success'],
                              res['success_travel'], self.success_m)

    def straight_from(self, opening_m: Any, theta3: Any, heading: Any) -> StraightArrays:
        """Straight-drive predictions from a mid-drive state (see DoorModel.straight_from)."""
        o0, t3, g = _as_arrays(opening_m, theta3, heading)
        res = _drawer_straight(self, t3, g, o0)
        return StraightArrays(t3, g, res['max'], res['travel'], res['limit'], res['success'],
                              res['success_travel'], self.success_m)

    def predict_straight(self, theta3_0: float, gamma: float) -> Prediction:
        arr = self.straight_arrays(theta3_0, gamma)
        travel = float(arr.travel_m)
        joints = self.opening_after(theta3_0, gamma, travel)
        return Prediction(float(arr.max_opening), travel, LIMITS[int(arr.limit_index)],
                          bool(arr.success), float(arr.success_travel_m), self.success_m,
                          float(theta3_0), float(gamma),
                          joints if joints is not None else (math.nan,) * 3)

    def opening_after(self, theta3_0: float, gamma: float,
                      travel_m: float) -> tuple[float, float, float] | None:
        if not (math.isfinite(travel_m) and travel_m >= 0.0):
            return None
        t3, g, s = _as_arrays(theta3_0, gamma, travel_m)
        res = _drawer_straight(self, t3, g, need_valid=True)
        if s > res['valid'] + 1e-12:
            return None
        opening, theta3 = _drawer_state(self, t3, g, res['sigma'], s)
        opening, theta3 = float(opening), float(theta3)
        if opening < -1e-9 or opening > self.travel_m + 1e-9:
            return None
        return max(opening, 0.0), theta3, float(_wrap(float(g) - theta3))

def _drawer_state(drawer: DrawerModel, t3: np.ndarray, g: np.ndarray, sigma: np.ndarray,
                  s: np.ndarray, o0: Any = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(opening, theta3) on branch sigma after travel s from opening o0 at wrist angle t3."""
    a = drawer.arm.arm_m
    x = -a * np.sin(t3) - s * np.sin(g)
    y = o0 + a * np.cos(t3) + s * np.cos(g)          # y minus (k + h)
    root = np.sqrt(np.maximum(a * a - x * x, 0.0))
    theta3 = np.arctan2(-x / a, sigma * root / a)
    return y - sigma * root, theta3


def _drawer_travel_to(drawer: DrawerModel, t3: np.ndarray, g: np.ndarray, sigma: np.ndarray,
                      target: np.ndarray, lo: Any, hi: Any, o0: Any = 0.0) -> np.ndarray:
    """First travel in [lo, hi] with opening == target: (A + s cg)^2 + (x0 - s sg)^2 = a^2."""
    a = drawer.arm.arm_m
    sg, cg = np.sin(g), np.cos(g)
    x0 = -a * np.sin(t3)
    big_a = a * np.cos(t3) + o0 - target
    half_b = big_a * cg - x0 * sg
    const = big_a * big_a + x0 * x0 - a * a
    disc = half_b * half_b - const
    root = np.sqrt(np.maximum(disc, 0.0))
    best = np.full(t3.shape, np.nan)
    for cand in (-half_b + root, -half_b - root):
        cand = np.where(np.abs(cand - lo) < 1e-12, lo, cand)
        opening, _ = _drawer_state(drawer, t3, g, sigma, np.maximum(cand, lo), o0)
        ok = ((disc >= -1e-12) & (cand >= lo - 1e-9) & (cand <= hi + 1e-9)
              & (np.abs(opening - target) < 1e-7))
        best = np.where(ok & ~(best < cand), np.maximum(cand, lo), best)
    return best


def _drawer_straight(drawer: DrawerModel, t3: np.ndarray, g: np.ndarray,
                     o0: np.ndarray | None = None, need_valid: bool = False
                     ) -> dict[str, np.ndarray]:
    """Closed-form straight drive for the drawer: opening(s) = y(s) - k - h - sigma sqrt(a^2-x^2).

    For sigma = +1 the opening is convex in s (monotone once it starts opening); for sigma = -1
    it is concave and peaks where theta4 = +-90 deg, at x = -a cos(gamma) (gamma > 0).
    """
    a = drawer.arm.arm_m
    o0 = np.zeros(t3.shape) if o0 is None else o0
    sg, cg = np.sin(g), np.cos(g)
    x0 = -a * np.sin(t3)
    cos3 = np.cos(t3)
    singular = np.abs(cos3) < _BRANCH_TOL
    sigma = np.where(singular, -1.0, np.sign(cos3))
    # |x(s)| = a with x(s) = x0 - s sg.
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        s_exit = np.where(sg > _EPS, (x0 + a) / sg, np.where(sg < -_EPS, (x0 - a) / sg, np.inf))
        s_exit = np.maximum(s_exit, 0.0)
        # Interior peak (sigma = -1 only): x* = -a cos(gamma) for gamma > 0, +a cos(gamma) < 0.
        x_peak = np.where(sg >= 0.0, -a * cg, a * cg)
        s_peak = np.where(np.abs(sg) > _EPS, (x0 - x_peak) / sg, np.inf)
    s_peak = np.where((sigma < 0.0) & (s_peak > 1e-12), s_peak, np.inf)
    closing = ~singular & (sigma * np.cos(g - t3) < -1e-12)
    exit_now = s_exit <= 1e-12
    peak_first = s_peak <= s_exit
    travel = np.minimum(s_peak, s_exit)
    travel_f = np.where(np.isfinite(travel), travel, 0.0)
    max_open, _ = _drawer_state(drawer, t3, g, sigma, travel_f, o0)
    limit = np.where(peak_first, LIMITS.index(LIMIT_CLOSING), LIMITS.index(LIMIT_ARM_STRETCHED))
    end = (max_open >= drawer.travel_m) | ~np.isfinite(travel)
    if np.any(end):
        s_end = _drawer_travel_to(drawer, t3, g, sigma, np.full(t3.shape, drawer.travel_m),
                                  0.0, np.where(np.isfinite(travel), travel, np.inf), o0)
        s_end = np.where(np.isnan(s_end), 0.0, s_end)
        travel = np.where(end, s_end, travel)
        max_open = np.where(end, drawer.travel_m, max_open)
        limit = np.where(end, LIMITS.index(LIMIT_DRAWER_END), limit)
    nothing = (closing | exit_now) & ~(end & (travel <= 0.0))
    max_open = np.where(nothing, o0, np.maximum(max_open, o0))
    travel = np.where(nothing, 0.0, travel)
    limit = np.where(nothing, np.where(exit_now, LIMITS.index(LIMIT_ARM_STRETCHED),
                                       LIMITS.index(LIMIT_CLOSING)), limit)
    # Valid until the exit, the travel end, or (past a peak) the drawer pushed shut again.
    if need_valid and np.any(np.isfinite(s_peak) & ~end):
        reclose = _drawer_travel_to(drawer, t3, g, sigma, np.zeros(t3.shape),
                                    np.where(np.isfinite(s_peak), s_peak, 0.0), s_exit, o0)
        reclose = np.where(np.isfinite(s_peak) & ~np.isnan(reclose), reclose, np.inf)
    else:
        reclose = np.full(t3.shape, np.inf)
    valid = np.where(end, travel, np.minimum(s_exit, reclose))
    valid = np.where(nothing, 0.0, valid)
    success = max_open >= drawer.success_m - 1e-12
    success_travel = np.full(t3.shape, np.nan)
    if np.any(success):
        st = _drawer_travel_to(drawer, t3, g, sigma, np.full(t3.shape, drawer.success_m),
                               0.0, travel, o0)
        st = np.where(o0 >= drawer.success_m - 1e-12, 0.0, st)
        success_travel = np.where(success, st, np.nan)
    return {'max': max_open, 'travel': travel, 'limit': limit.astype(int), 'sigma': sigma,
            'success': success, 'success_travel': success_travel, 'end': travel,
            'valid': valid}


# ---- profiles and config -------------------------------------------------------------------

def model_for(profile: ObjectProfile | str, arm: ArmGeometry | None = None,
              objects: Mapping[str, ObjectProfile] | None = None) -> DoorModel | DrawerModel:
    """The kinematic model of a profile (or of a named profile of doors.yaml) with its success
    threshold; `arm` defaults to robot.yaml's."""
    if isinstance(profile, str):
        objects = objects if objects is not None else load_objects()
        if profile not in objects:
            raise KeyError(f'unknown object {profile!r}; known: {", ".join(objects)}')
        profile = objects[profile]
    arm = arm if arm is not None else load_robot().arm
    if profile.kind == DRAWER:
        return DrawerModel(profile.travel_m, profile.knob_m, arm, success_threshold(profile))
    return DoorModel(profile.radius_m, profile.knob_m, arm, success_threshold(profile),
                     stop_angle_rad=profile.stop_angle_rad)


def success_threshold(profile: ObjectProfile) -> float:
    """Success opening: eq. 9 (clearance), a fixed angle (cabinets 90 deg) or a travel fraction.

    The profile loader has checked that the criterion suits the kind and the radius."""
    if profile.success_criterion == 'travel_fraction':
        return profile.success_travel_fraction * profile.travel_m
    if profile.success_criterion == 'angle':
        return profile.success_angle_rad
    return door_success_angle(profile.radius_m, profile.success_clearance_m)


@dataclass(frozen=True)
class RobotProfile:
    """The robot as the kinematics and the planner use it: the arm's links, the base footprint
    and the arm mount on base_link (built from robot.yaml by `load_robot`)."""

    arm: ArmGeometry
    footprint_length_m: float
    footprint_width_m: float
    height_m: float
    mount_x_m: float
    mount_y_m: float
    grasp_height_m: float

    @classmethod
    def from_geometry(cls, geometry: RobotGeometry) -> RobotProfile:
        return cls(ArmGeometry(geometry.arm_length_m, geometry.hand_length_m),
                   geometry.footprint_length_m, geometry.footprint_width_m, geometry.height_m,
                   geometry.mount_x_m, geometry.mount_y_m, geometry.grasp_height_m)

    def base_pose(self, x_m: float, y_m: float, phi_rad: float) -> tuple[float, float, float]:
        """base_link (x, y, yaw) in the door frame for a platform point pose (x, y, phi).

        The platform's heading phi is from +Y, so base_link's yaw from +X is phi + pi/2.
        """
        yaw = phi_rad + math.pi / 2
        c, s = math.cos(yaw), math.sin(yaw)
        return (x_m - (c * self.mount_x_m - s * self.mount_y_m),
                y_m - (s * self.mount_x_m + c * self.mount_y_m), yaw)

    def platform_pose(self, base_x_m: float, base_y_m: float,
                      base_yaw_rad: float) -> tuple[float, float, float]:
        """Inverse of base_pose: the theta4 axis position and phi from a base_link pose."""
        c, s = math.cos(base_yaw_rad), math.sin(base_yaw_rad)
        return (base_x_m + c * self.mount_x_m - s * self.mount_y_m,
                base_y_m + s * self.mount_x_m + c * self.mount_y_m,
                _wrap(base_yaw_rad - math.pi / 2))

    def footprint(self, x_m: Any, y_m: Any, phi_rad: Any) -> np.ndarray:
        """Corners (..., 4, 2) of the base rectangle for platform poses (vectorised)."""
        x, y, phi = _as_arrays(x_m, y_m, phi_rad)
        yaw = phi + math.pi / 2
        c, s = np.cos(yaw), np.sin(yaw)
        half_l, half_w = self.footprint_length_m / 2, self.footprint_width_m / 2
        local = np.array([[half_l, half_w], [-half_l, half_w], [-half_l, -half_w],
                          [half_l, -half_w]]) - np.array([self.mount_x_m, self.mount_y_m])
        cx = x[..., None] + c[..., None] * local[:, 0] - s[..., None] * local[:, 1]
        cy = y[..., None] + s[..., None] * local[:, 0] + c[..., None] * local[:, 1]
        return np.stack([cx, cy], axis=-1)


def load_robot(path: str | Path | None = None) -> RobotProfile:
    """robot.yaml (`path`, default the installed one) as a RobotProfile."""
    return RobotProfile.from_geometry(load_robot_geometry(path))
