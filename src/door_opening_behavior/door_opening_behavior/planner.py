"""Success maps and the start-pose planner: pick (theta3_0, gamma) for an objective.

The map evaluates the closed-form straight-drive prediction of every cell of a
(theta3_0, gamma) grid at once (numpy), so a 1-degree map takes milliseconds and the planner can
re-plan online. Optionally the base footprint must stay inside a free-space polygon (a corridor,
a landing) for the whole drive: with a straight drive at a constant heading the swept footprint is
itself a rectangle, from the start pose's rear to the end pose's front. ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from door_opening_behavior.kinematics import (
    DoorModel,
    DrawerModel,
    Prediction,
    RobotProfile,
    StraightArrays,
    _door_p0,
    _door_theta1,
)

OBJECTIVES = ('opening', 'time')
PAPER_ANGLES_RAD = tuple(math.radians(v) for v in (0.0, 30.0, 60.0, 90.0))


@dataclass(frozen=True)
class SuccessMap:
    """Predictions over a grid: arrays are indexed [theta3 index, gamma index]."""

    theta3_rad: np.ndarray
    gamma_rad: np.ndarray
    result: StraightArrays
    fits: np.ndarray | None = None       # footprint inside the free space for the whole drive

    @property
    def feasible(self) -> np.ndarray:
        return self.result.success if self.fits is None else self.result.success & self.fits


@dataclass(frozen=True)
class Plan:
    """The chosen start pose and what the straight drive from it is predicted to do."""

    objective: str
    theta3_0_rad: float
    gamma_rad: float
    prediction: Prediction
    drive_m: float            # how far to drive: to success ('time'), to the max ('opening')
    candidates: int           # grid cells evaluated
    feasible: int             # of which succeed (and fit the free space)


def grid(step_rad: float, low_rad: float = 0.0, high_rad: float = math.pi / 2) -> np.ndarray:
    """Angles from low to high inclusive at step (the paper: 0..90 deg at 1 deg)."""
    if not (math.isfinite(step_rad) and step_rad > 0.0):
        raise ValueError(f'grid step must be positive, got {step_rad}')
    if high_rad < low_rad:
        raise ValueError('grid range is empty')
    count = int(math.floor((high_rad - low_rad) / step_rad + 1e-9)) + 1
    return low_rad + step_rad * np.arange(count)


def corridor(width_m: float, x_min_m: float = -20.0, x_max_m: float = 20.0) -> np.ndarray:
    """A hall along the door's wall: free space 0 <= y <= width (the wall is y = 0)."""
    if not (math.isfinite(width_m) and width_m > 0.0):
        raise ValueError(f'corridor width must be positive, got {width_m}')
    return np.array([[x_min_m, 0.0], [x_max_m, 0.0], [x_max_m, width_m], [x_min_m, width_m]])


def parse_polygon(text: str) -> np.ndarray:
    """'x,y;x,y;...' (metres, door frame) -> (N, 2) array; at least 3 finite vertices."""
    try:
        pts = np.array([[float(v) for v in item.split(',')] for item in text.split(';')
                        if item.strip()])
    except ValueError as exc:
        raise ValueError(f'polygon must be "x,y;x,y;...": {exc}') from exc
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise ValueError('polygon needs at least 3 finite "x,y" vertices')
    return pts


def success_map(model: DoorModel | DrawerModel, step_rad: float = math.radians(1.0),
                theta3_range: tuple[float, float] = (0.0, math.pi / 2),
                gamma_range: tuple[float, float] = (0.0, math.pi / 2),
                free_space: np.ndarray | None = None,
                robot: RobotProfile | None = None, drive_to: str = 'success') -> SuccessMap:
    """Predict every (theta3_0, gamma) cell; with free_space also check the swept footprint.

    drive_to: 'success' = the base stops at the success threshold where it is reached (what
    the door_opener does), 'max' = it drives on to the largest opening.
    """
    t3 = grid(step_rad, *theta3_range)
    g = grid(step_rad, *gamma_range)
    tt, gg = np.meshgrid(t3, g, indexing='ij')
    result = model.straight_arrays(tt, gg)
    fits = None
    if free_space is not None:
        if robot is None:
            raise ValueError('a free-space check needs the robot footprint')
        if drive_to not in ('success', 'max'):
            raise ValueError(f"drive_to must be 'success' or 'max', got {drive_to!r}")
        travel = result.travel_m
        if drive_to == 'success':
            travel = np.where(result.success, result.success_travel_m, result.travel_m)
        fits = swept_footprint_fits(model, robot, tt, gg, travel, free_space)
    return SuccessMap(t3, g, result, fits)


def swept_corners(model: DoorModel | DrawerModel, robot: RobotProfile, theta3_0: Any,
                  gamma: Any, travel_m: Any) -> np.ndarray:
    """Corners (..., 4, 2) of the rectangle the base sweeps driving travel_m at heading gamma."""
    t3, g, s = np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                     for v in (theta3_0, gamma, travel_m)))
    x0, y0, _ = _start_pose_arrays(model, t3, g)
    fwd = np.stack([-np.sin(g), np.cos(g)], axis=-1)          # base x axis (drive direction)
    left = np.stack([-np.cos(g), -np.sin(g)], axis=-1)        # base y axis
    p0 = np.stack([x0, y0], axis=-1)
    centre0 = p0 - robot.mount_x_m * fwd - robot.mount_y_m * left
    half_l, half_w = robot.footprint_length_m / 2, robot.footprint_width_m / 2
    rear = centre0 - half_l * fwd
    front = centre0 + (half_l + np.maximum(s, 0.0))[..., None] * fwd
    return np.stack([front + half_w * left, rear + half_w * left, rear - half_w * left,
                     front - half_w * left], axis=-2)


def _start_pose_arrays(model: DoorModel | DrawerModel, t3: np.ndarray,
                       g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if isinstance(model, DoorModel):
        x0, y0 = _door_p0(model, np.zeros(t3.shape), t3)
    else:
        a = model.arm.arm_m
        x0 = -a * np.sin(t3)
        y0 = model.knob_m + model.arm.hand_m + a * np.cos(t3)
    return x0, y0, g


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of points (..., 2) against a simple polygon (M, 2); vectorised."""
    px, py = points[..., 0], points[..., 1]
    inside = np.zeros(px.shape, dtype=bool)
    xj, yj = polygon[-1]
    for xi, yi in polygon:
        crosses = (yi > py) != (yj > py)
        with np.errstate(divide='ignore', invalid='ignore'):
            x_cut = (xj - xi) * (py - yi) / (yj - yi) + xi
        inside ^= crosses & (px < x_cut)
        xj, yj = xi, yi
    return inside


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def rectangles_inside(corners: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """True where the rectangle (..., 4, 2) lies inside the polygon: its corners are inside,
    no polygon vertex is inside it and no polygon edge crosses one of its edges."""
    ok = np.all(points_in_polygon(corners, polygon), axis=-1)
    # Polygon vertices strictly inside the rectangle (edge-side test, corners counter-clockwise
    # or clockwise: use consistent signs).
    a, b = corners, np.roll(corners, -1, axis=-2)
    ex, ey = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]            # (..., 4)
    for vx, vy in polygon:
        side = _cross(ex, ey, vx - a[..., 0], vy - a[..., 1])
        strictly = np.all(side > 1e-12, axis=-1) | np.all(side < -1e-12, axis=-1)
        ok &= ~strictly
    # Proper crossings between polygon edges and rectangle edges.
    q_prev = polygon[-1]
    for q in polygon:
        fx, fy = q[0] - q_prev[0], q[1] - q_prev[1]
        d1 = _cross(ex, ey, q_prev[0] - a[..., 0], q_prev[1] - a[..., 1])
        d2 = _cross(ex, ey, q[0] - a[..., 0], q[1] - a[..., 1])
        d3 = _cross(fx, fy, a[..., 0] - q_prev[0], a[..., 1] - q_prev[1])
        d4 = _cross(fx, fy, b[..., 0] - q_prev[0], b[..., 1] - q_prev[1])
        proper = (d1 * d2 < -1e-15) & (d3 * d4 < -1e-15)
        ok &= ~np.any(proper, axis=-1)
        q_prev = q
    return ok


def swept_footprint_fits(model: DoorModel | DrawerModel, robot: RobotProfile, theta3_0: Any,
                         gamma: Any, travel_m: Any, free_space: np.ndarray) -> np.ndarray:
    """Whether the base stays inside free_space from the start pose through travel_m."""
    corners = swept_corners(model, robot, theta3_0, gamma, travel_m)
    return rectangles_inside(corners, np.asarray(free_space, dtype=float))


def door_sweep_hits_base(model: DoorModel, robot: RobotProfile, theta3_0: Any, gamma: Any,
                         travel_m: Any, leaf_width_m: float | None = None,
                         samples: int = 24) -> np.ndarray:
    """Whether the door leaf (hinge to its free edge) crosses the base footprint while driving.

    The leaf is sampled at `samples` points of the drive; the paper's tyre/door interference
    (its Section IV.C) shows up here. Vectorised over the start poses.
    """
    t3, g, s_end = np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                         for v in (theta3_0, gamma, travel_m)))
    leaf = model.radius_m + 0.05 if leaf_width_m is None else leaf_width_m
    x0, y0 = _door_p0(model, np.zeros(t3.shape), t3)
    sigma = np.where(np.abs(np.cos(t3 - model.beta_rad)) < 1e-9, -1.0,
                     np.sign(np.cos(t3 - model.beta_rad)))
    hit = np.zeros(t3.shape, dtype=bool)
    half_l, half_w = robot.footprint_length_m / 2, robot.footprint_width_m / 2
    fwd = np.stack([-np.sin(g), np.cos(g)], axis=-1)
    left = np.stack([-np.cos(g), -np.sin(g)], axis=-1)
    for frac in np.linspace(0.0, 1.0, samples):
        s = frac * np.where(np.isfinite(s_end), s_end, 0.0)
        theta1 = np.maximum(_door_theta1(model, x0, y0, g, sigma, s), 0.0)
        p = np.stack([x0 - s * np.sin(g), y0 + s * np.cos(g)], axis=-1)
        centre = p - robot.mount_x_m * fwd - robot.mount_y_m * left
        # Leaf endpoints in the base frame: segment (0,0) -> leaf*(cos, sin).
        tip = np.stack([leaf * np.cos(theta1), leaf * np.sin(theta1)], axis=-1)
        rel0 = -centre
        rel1 = tip - centre
        u0 = np.stack([np.sum(rel0 * fwd, -1), np.sum(rel0 * left, -1)], axis=-1)
        u1 = np.stack([np.sum(rel1 * fwd, -1), np.sum(rel1 * left, -1)], axis=-1)
        hit |= _segment_hits_box(u0, u1, half_l, half_w)
    return hit


def _segment_hits_box(p0: np.ndarray, p1: np.ndarray, hx: float, hy: float) -> np.ndarray:
    """Liang-Barsky: does the segment p0->p1 (..., 2) meet the box |x| <= hx, |y| <= hy?"""
    t_lo = np.zeros(p0.shape[:-1])
    t_hi = np.ones(p0.shape[:-1])
    d = p1 - p0
    for axis, h in ((0, hx), (1, hy)):
        pa, da = p0[..., axis], d[..., axis]
        with np.errstate(divide='ignore', invalid='ignore'):
            ta = (-h - pa) / da
            tb = (h - pa) / da
        t_near = np.where(da != 0, np.minimum(ta, tb), -np.inf)
        t_far = np.where(da != 0, np.maximum(ta, tb), np.inf)
        outside = (da == 0) & (np.abs(pa) > h)
        t_lo = np.where(outside, np.inf, np.maximum(t_lo, t_near))
        t_hi = np.minimum(t_hi, t_far)
    return t_lo <= t_hi


def segment_box_distance_m(p0, p1, half_l: float, half_w: float) -> float:
    """Distance between the segment p0-p1 (two (x, y) points) and the box |x| <= half_l,
    |y| <= half_w; 0 where they meet."""
    (ax, ay), (bx, by) = (float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1]))
    if bool(_segment_hits_box(np.array([ax, ay]), np.array([bx, by]), half_l, half_w)):
        return 0.0

    def to_box(x: float, y: float) -> float:
        return math.hypot(max(abs(x) - half_l, 0.0), max(abs(y) - half_w, 0.0))

    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy

    def to_segment(x: float, y: float) -> float:
        t = 0.0 if length2 == 0.0 else min(1.0, max(0.0, ((x - ax) * dx + (y - ay) * dy)
                                                     / length2))
        return math.hypot(x - ax - t * dx, y - ay - t * dy)

    corners = ((half_l, half_w), (-half_l, half_w), (-half_l, -half_w), (half_l, -half_w))
    return min(to_box(ax, ay), to_box(bx, by), *(to_segment(x, y) for x, y in corners))


def drive_time_s(distance_m: float, speed_mps: float, accel_mps2: float) -> float:
    """Time to cover distance_m from rest with a trapezoidal (or triangular) speed profile."""
    if not math.isfinite(distance_m) or distance_m < 0:
        return math.nan
    if speed_mps <= 0 or accel_mps2 <= 0:
        raise ValueError('speed and acceleration must be positive')
    ramp = speed_mps * speed_mps / accel_mps2
    if distance_m >= ramp:
        return distance_m / speed_mps + speed_mps / accel_mps2
    return 2.0 * math.sqrt(distance_m / accel_mps2)


def plan(model: DoorModel | DrawerModel, objective: str = 'opening',
         step_rad: float = math.radians(1.0),
         theta3_range: tuple[float, float] = (0.0, math.pi / 2),
         gamma_range: tuple[float, float] = (0.0, math.pi / 2),
         free_space: np.ndarray | None = None, robot: RobotProfile | None = None,
         avoid_door_hits: bool = True, leaf_width_m: float | None = None,
         margin: float | None = None) -> Plan | None:
    """Pick (theta3_0, gamma) for the largest opening or the shortest drive to success.

    'opening': the largest predicted opening (ties: the shorter drive to success, then the
    shorter drive). 'time': among the successes, the shortest drive to the success threshold;
    if none succeeds, falls back to the largest opening. Only cells whose swept footprint fits
    the free space are considered when one is given, and (doors, avoid_door_hits) only cells
    where the swinging leaf stays clear of the base until the base stops; None if none is left.
    For 'time' the predicted maximum must clear the threshold by `margin` (default 5 deg for a
    door, 3 cm for a drawer: the paper's simulation deviates by up to 5.5 deg), so the pick does
    not succeed only in the instant before the arm stretches; without such a cell, no margin.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f'objective must be one of {OBJECTIVES}, got {objective!r}')
    smap = success_map(model, step_rad, theta3_range, gamma_range, free_space, robot,
                       drive_to='success' if objective == 'time' else 'max')
    res = smap.result
    allowed = np.ones(res.max_opening.shape, dtype=bool) if smap.fits is None else smap.fits
    succ_travel = np.where(res.success & allowed, res.success_travel_m, np.inf)
    succ_travel = np.where(np.isnan(succ_travel), np.inf, succ_travel)
    if objective == 'time':
        if margin is None:
            margin = math.radians(5.0) if isinstance(model, DoorModel) else 0.03
        robust = res.max_opening >= model.success_rad + margin
        if np.isfinite(np.where(robust, succ_travel, np.inf)).any():
            succ_travel = np.where(robust, succ_travel, np.inf)
    if objective == 'time' and np.isfinite(succ_travel).any():
        score = succ_travel
        drive = np.where(np.isfinite(succ_travel), succ_travel, res.travel_m)
    else:
        opening = np.where(allowed, res.max_opening, -np.inf)
        # Lexicographic: opening first (to 1e-9), then the drive to success, then the drive.
        score = -np.round(opening, 9) * 1e6 + np.minimum(succ_travel, 1e3) + res.travel_m * 1e-3
        score = np.where(allowed, score, np.inf)
        drive = res.travel_m
    order = np.argsort(score, axis=None, kind='stable')
    order = order[np.isfinite(score.ravel()[order])]
    if order.size == 0:
        return None
    flat = int(order[0])
    if avoid_door_hits and isinstance(model, DoorModel):
        robot = robot or _default_robot(model)
        tt, gg = np.meshgrid(smap.theta3_rad, smap.gamma_rad, indexing='ij')
        flat = -1
        for start in range(0, order.size, 512):     # best candidates first, in chunks
            chunk = order[start:start + 512]
            hits = door_sweep_hits_base(model, robot, tt.ravel()[chunk], gg.ravel()[chunk],
                                        drive.ravel()[chunk], leaf_width_m)
            clear = np.flatnonzero(~hits)
            if clear.size:
                flat = int(chunk[clear[0]])
                break
        if flat < 0:
            return None
    i, j = np.unravel_index(flat, res.max_opening.shape)
    t3, g = float(smap.theta3_rad[i]), float(smap.gamma_rad[j])
    pred = model.predict_straight(t3, g)
    drive_m = pred.success_travel_m if (objective == 'time' and pred.success) else pred.travel_m
    return Plan(objective, t3, g, pred, float(drive_m), int(res.max_opening.size),
                int(np.count_nonzero(smap.feasible)))


def _default_robot(model: DoorModel | DrawerModel) -> RobotProfile:
    from door_opening_behavior.kinematics import load_robot

    robot = load_robot()
    return RobotProfile(model.arm, robot.footprint_length_m, robot.footprint_width_m,
                        robot.height_m, robot.mount_x_m, robot.mount_y_m, robot.grasp_height_m)


