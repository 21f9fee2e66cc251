"""Door opening estimated from base odometry through the kinematics, and the trial plan.

While the clutches are open the arm's encoders (on the motor side) see nothing, so the only
measurement of the door is where the base is. With the grasp rigid (theta2 = 0) the chain
hinge -> handle -> wrist -> platform is closed, and the platform pose fixes theta1 by the
inverse kinematics (eqs. 5-8). We use odometry *relative to the grasp*: the base motion since
the drive-away started is composed with the nominal grasp pose in the door frame, so the estimate
starts at exactly 0 (door shut) whatever error the approach left in the odom frame.

`plan_from_grasp` is the operator's start: the robot already holds the shut handle, placed
by hand; the door's pose is inferred from where the arm holds the plate (`door_pose_from_grasp`)
and the plan runs from there, or is refused when its drive is predicted to fall short.

`plan_trial` turns parameters (object, door pose in odom, theta3_0, gamma or auto) into the
sequencer's `TrialPlan`: the grasp pose, arm targets, the success target, the estimate callable,
where the straight drive must stop to keep the arm in its workspace, and the course model that
re-plans the heading from the estimate when course correction is on.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from atrv_common.profiles import ObjectProfile
from door_opening_behavior.approach import Pose2D, wrap_angle
from door_opening_behavior.braking import next_speed_mps, stopping_margin_m
from door_opening_behavior.conversions import (
    PITCH_JOINT,
    THETA3_JOINT,
    THETA4_JOINT,
    paper_to_joints,
)
from door_opening_behavior.corrected import (
    CorrectedResult,
    CourseCorrector,
    FreeSpace,
    corrected_drive,
)
from door_opening_behavior.hinge import hinge_mirror
from door_opening_behavior.kinematics import (
    LIMIT_ARM_FOLDED,
    LIMIT_ARM_STRETCHED,
    DoorModel,
    DrawerModel,
    Prediction,
    RobotProfile,
    model_for,
)
from door_opening_behavior.load import (
    MAGNET_LOAD_FRACTION,
    ObjectLoad,
    ahead_profile,
    arm_lever_m,
    corrected_path_profile,
    speed_limits_mps,
    turn_accel_limit_radps2,
    turn_coupling_per_radps2,
)
from door_opening_behavior.sequencer import CourseStep, DoorEstimate, TrialPlan

# A jump of the estimate larger than this between ticks means the IK switched branch or the
# pose went through a singularity: the estimate is no longer trustworthy.
_MAX_STEP_RAD = 0.35
# A stretched arm may fall this short of the plate: the magnet pulls in over about a centimetre.
_REACH_SLACK_M = 0.005
# Course correction turns no tighter than this (1/m, a 0.25 m radius; the skid-steer base turns
# about its centre, in place if asked). What the arm mount 0.45 m behind that centre feels is the
# turn rate (it swings sideways at 0.45 m x the rate): the drive slows so that the rate stays
# within `course_max_turn_rate_radps` (1 rad/s: 0.25 m/s at this curvature).
COURSE_CURVATURE_PER_M = 4.0
# Its headings keep this much straight travel before the platform point comes within
# COURSE_REACH_MARGIN_M of the arm's reach: odometry runs a tick and the base's response behind
# the base, the simulated door ran up to 7 deg ahead of its estimate near the reach, and the
# drive's speed is planned from the room beyond it (millimetres past the reach tear the grasp
# off).
COURSE_ROOM_M = 0.05
COURSE_REACH_MARGIN_M = 0.06
# Within this band outside that margin the corrected drive slows, to this speed at the margin.
COURSE_SLOW_BAND_M = 0.1
COURSE_SLOW_SPEED_MPS = 0.2
# And the base footprint this far from the wall plane, and further from the door leaf: near the
# reach the simulated door ran up to 6 deg ahead of its estimate, 0.1 m at the human leaf's edge.
COURSE_WALL_CLEARANCE_M = 0.05
COURSE_LEAF_CLEARANCE_M = 0.1
# The magnet's pull-off force when door_opener is not told (sim_world's breakaway_force_n).
MAGNET_HOLD_FORCE_N = 150.0


class DoorEstimator:
    """Stateful (branch by continuity) estimator for one trial."""

    def __init__(self, model: DoorModel | DrawerModel, robot: RobotProfile,
                 theta3_0_rad: float, gamma_rad: float) -> None:
        self.model = model
        self.robot = robot
        self.theta3_0_rad = theta3_0_rad
        self.gamma_rad = gamma_rad
        px, py, phi = model.start_pose(theta3_0_rad, gamma_rad)
        self.grasp_platform = (px, py, phi)
        self.grasp_base = Pose2D(*robot.base_pose(px, py, phi))   # base_link in the door frame
        self._near = (0.0, theta3_0_rad)

    @property
    def state(self) -> tuple[float, float]:
        """(opening, theta3) of the last successful estimate."""
        return self._near

    def platform_in_door(self, motion: Pose2D) -> tuple[float, float, float]:
        base = self.grasp_base.compose(motion)
        return self.robot.platform_pose(base.x_m, base.y_m, base.yaw_rad)

    def estimate(self, motion: Pose2D) -> DoorEstimate | None:
        """Opening for base motion `motion` since the grasp (in the base frame at the grasp)."""
        x, y, phi = self.platform_in_door(motion)
        sol = self.model.inverse(x, y, phi, near=self._near)
        if sol is None:
            return None
        opening, theta3, theta4 = sol
        if self.model.kind == 'door' and abs(opening - self._near[0]) > _MAX_STEP_RAD:
            return None
        self._near = (opening, theta3)
        return DoorEstimate(opening=opening, joints=paper_to_joints(theta3, theta4))


def grasp_arm_angles(model: DoorModel | DrawerModel, robot: RobotProfile, base_in_door: Pose2D,
                     near: tuple[float, float], max_tilt_rad: float,
                     plate_offset_m: tuple[float, float] = (0.0, 0.0)
                     ) -> tuple[float, float, float] | None:
    """(theta3, theta4, hand tilt) that put the magnet on the (shut) handle from this base pose.

    Two links (a: theta4 -> theta3 axis, h: theta3 axis -> magnet) from the platform point to the
    plate: of the two elbow solutions the one nearest `near` = (theta3, theta4). The hand then
    meets the plate tilted by the returned angle from the door normal (0 at the nominal pose);
    None if the plate is out of reach or the tilt exceeds `max_tilt_rad`. `plate_offset_m`
    (across the door along +X, into it along -Y) aims the magnet that far from the plate's
    face centre instead: the guarded search's points.
    """
    px, py, phi = robot.platform_pose(base_in_door.x_m, base_in_door.y_m, base_in_door.yaw_rad)
    a, h = model.arm.arm_m, model.arm.hand_m
    mx = (model.radius_m if model.kind == 'door' else 0.0) + plate_offset_m[0]
    my = model.knob_m - plate_offset_m[1]
    dx, dy = px - mx, py - my
    dist = math.hypot(dx, dy)
    if abs(a - h) + 1e-6 < dist < a + h + _REACH_SLACK_M:
        dist = min(dist, a + h - 1e-9)   # a hair beyond reach: stretched, the magnet closes it
    else:
        return None
    norm = math.hypot(dx, dy)
    ux, uy = dx / norm, dy / norm
    along = (h * h - a * a + dist * dist) / (2.0 * dist)
    across = math.sqrt(max(0.0, h * h - along * along))
    best = None
    for sign in (1.0, -1.0):
        wx = mx + along * ux - sign * across * uy
        wy = my + along * uy + sign * across * ux
        tilt = math.atan2(-(wx - mx), wy - my)
        t23 = math.atan2(-(px - wx), py - wy)
        theta3 = wrap_angle(t23 - tilt)
        theta4 = wrap_angle(phi - t23)
        cost = abs(wrap_angle(theta3 - near[0])) + abs(wrap_angle(theta4 - near[1]))
        if best is None or cost < best[0]:
            best = (cost, theta3, theta4, tilt)
    _, theta3, theta4, tilt = best
    if abs(tilt) > max_tilt_rad:
        return None
    return theta3, theta4, tilt


def _grasp_wrist(model: DoorModel | DrawerModel, robot: RobotProfile, base_in_door: Pose2D,
                 near: tuple[float, float], max_tilt_rad: float,
                 plate_offset_m: tuple[float, float] = (0.0, 0.0)
                 ) -> tuple[tuple[float, float, float], tuple[float, float]] | None:
    """(platform pose, theta3 axis position) of the arm re-aimed at the shut handle from this
    base pose (`grasp_arm_angles`), all in the object's frame; None where it cannot reach."""
    sol = grasp_arm_angles(model, robot, base_in_door, near, max_tilt_rad, plate_offset_m)
    if sol is None:
        return None
    theta3, _theta4, tilt = sol
    px, py, phi = robot.platform_pose(base_in_door.x_m, base_in_door.y_m, base_in_door.yaw_rad)
    t23 = theta3 + tilt
    a = model.arm.arm_m
    return (px, py, phi), (px + a * math.sin(t23), py - a * math.cos(t23))


def _workspace_exit_m(model: DoorModel | DrawerModel, platform: tuple[float, float, float],
                      wrist: tuple[float, float], limit: str) -> float | None:
    """First travel of a straight drive along the platform's heading where the arm, its theta3
    axis held to the object at `wrist`, stretches out (or folds back: `limit`)."""
    px, py, phi = platform
    ux, uy = -math.sin(phi), math.cos(phi)
    a = model.arm.arm_m
    if model.kind == 'drawer':
        if abs(ux) < 1e-12:
            return None
        cands = [(wrist[0] + side * a - px) / ux for side in (1.0, -1.0)]
    else:
        r1 = math.hypot(*wrist)
        radius = r1 + a if limit == LIMIT_ARM_STRETCHED else abs(r1 - a)
        along = px * ux + py * uy
        disc = along * along - (px * px + py * py - radius * radius)
        if disc < 0.0:
            return None
        root = math.sqrt(disc)
        cands = [-along - root, -along + root]
    ahead = [c for c in cands if c > 1e-9]
    return min(ahead) if ahead else None


def straight_end_from_grasp(model: DoorModel | DrawerModel, robot: RobotProfile,
                            theta3_0_rad: float, gamma_rad: float, base_in_door: Pose2D,
                            max_tilt_rad: float,
                            plate_offset_m: tuple[float, float] = (0.0, 0.0)) -> float:
    """Travel to the end of the straight drive from where the base really grasped (the magnet
    found the plate `plate_offset_m` from where odometry put it: `grasp_arm_angles`).

    The approach stops within its tolerances of the planned grasp pose and the arm re-aims the
    magnet from there, so the chain the drive pulls is not quite the planned one: a degree of
    heading moves the human door's arm-stretched end by some 2.5 cm. Where the arm stretching out
    or folding back ends the planned drive, its end moves by what the annulus exit moves between
    the planned and the real grasp; any other end (door stop, drawer end, closing) stays."""
    pred = model.predict_straight(theta3_0_rad, gamma_rad)
    if pred.limit not in (LIMIT_ARM_STRETCHED, LIMIT_ARM_FOLDED):
        return pred.travel_m
    near = (theta3_0_rad, gamma_rad - theta3_0_rad)
    px, py, phi = model.start_pose(theta3_0_rad, gamma_rad)
    planned = _grasp_wrist(model, robot, Pose2D(*robot.base_pose(px, py, phi)), near, math.pi)
    real = _grasp_wrist(model, robot, base_in_door, near, max_tilt_rad, plate_offset_m)
    if planned is None or real is None:
        return pred.travel_m
    exit_planned = _workspace_exit_m(model, *planned, pred.limit)
    exit_real = _workspace_exit_m(model, *real, pred.limit)
    if exit_planned is None or exit_real is None:
        return pred.travel_m
    return max(0.0, pred.travel_m + exit_real - exit_planned)


def pre_grasp_standoff_m(robot: RobotProfile, grasp_base_in_door: Pose2D, *,
                         min_m: float = 0.5, max_m: float = 3.0,
                         clearance_m: float = 0.15) -> float:
    """How far in front of the grasp pose (along its heading) the approach turns and brings
    the arm out: far enough that the base with the arm at home (straight back) can spin in
    place without reaching the wall plane y = 0, within [min_m, max_m]."""
    radius = _turn_radius_m(robot, clearance_m)
    away = math.sin(grasp_base_in_door.yaw_rad)        # +Y component of the heading
    short = radius - grasp_base_in_door.y_m
    if short <= 0.0:
        return min_m
    if away <= 1e-3:
        return max_m
    return min(max_m, max(min_m, short / away))


@dataclass(frozen=True)
class GammaChoice:
    theta3_0_rad: float
    gamma_rad: float
    predicted_time_s: float
    how: str
    speed_mps: float = 1.0


def drive_time_s(target_m: np.ndarray, end_m: np.ndarray, speed_mps: float,
                 accel_mps2: float, reaction_s: float = 0.25, dt_s: float = 0.02,
                 max_s: float = 20.0, with_stop: bool = False):
    """Time to reach `target_m` under the sequencer's drive rule (braking.py), for arrays of
    candidates: accelerate at `accel_mps2` up to `speed_mps`; brake at the same rate from the
    moment the stopping margin (`reaction_s`: its look-ahead plus the base response) would
    carry the base past `end_m`. inf if never. Simulated on the sequencer's tick, vectorised
    over the candidates. `with_stop`: also return where the base comes to rest when it brakes
    at the target (for collision checks)."""
    target, end = np.broadcast_arrays(np.atleast_1d(np.asarray(target_m, dtype=float)),
                                      np.atleast_1d(np.asarray(end_m, dtype=float)))
    s = np.zeros(target.shape)
    v = np.zeros(target.shape)
    braking = np.zeros(target.shape, dtype=bool)
    hit = np.where(np.isfinite(target) & (target <= 0.0), 0.0, np.inf)
    v_hit = np.zeros(target.shape)
    live = np.isfinite(target) & np.isfinite(end)
    a = accel_mps2
    for k in range(int(max_s / dt_s)):
        braking |= s + stopping_margin_m(v, a, reaction_s) > end
        v = next_speed_mps(v, speed_mps, braking, a * dt_s)
        s = s + v * dt_s
        new = live & np.isinf(hit) & (s >= target)
        hit = np.where(new, (k + 1) * dt_s, hit)
        v_hit = np.where(new, v, v_hit)
        if not np.any(live & np.isinf(hit) & ~(braking & (v <= 0.0))):
            break
    if not with_stop:
        return hit
    stop = np.where(np.isfinite(hit),
                    np.minimum(end, target + stopping_margin_m(v_hit, a, reaction_s)),
                    end)
    return hit, stop


def approachable(model: DoorModel | DrawerModel, robot: RobotProfile, theta3_0: np.ndarray,
                 gamma: np.ndarray, max_standoff_m: float = 3.0) -> np.ndarray:
    """Whether the approach can reach the grasp pose: somewhere within `max_standoff_m` back
    along the grasp line the robot can turn in place clear of the wall (the same rule as
    `pre_grasp_standoff_m`), vectorised."""
    from door_opening_behavior.planner import _start_pose_arrays

    t3, g = np.broadcast_arrays(np.asarray(theta3_0, dtype=float), np.asarray(gamma, float))
    _, py, _ = _start_pose_arrays(model, t3, g)
    centre_y = py - robot.mount_x_m * np.cos(g) - robot.mount_y_m * np.sin(g)
    return centre_y + max_standoff_m * np.cos(g) >= _turn_radius_m(robot)


def _in_front_of_wall(clearance_m: float) -> np.ndarray:
    """The free space in the door frame: everything `clearance_m` or more in front of the
    wall (the door frame's x axis), as a polygon for planner.swept_footprint_fits."""
    return np.array([[-50.0, clearance_m], [50.0, clearance_m], [50.0, 50.0], [-50.0, 50.0]])


def unreachable_reason(model: DoorModel | DrawerModel, robot: RobotProfile,
                       theta3_0_rad: float, gamma_rad: float) -> str | None:
    """Why the robot cannot get to the grasp of this start pose at all, or None: the base
    there would overlap the wall, or there is no room in front of the wall to turn onto the
    grasp line (the approach's own rule). Such a trial could only end in an approach timeout
    against the wall."""
    from door_opening_behavior import planner

    t3, g = np.array([theta3_0_rad]), np.array([gamma_rad])
    wall = _in_front_of_wall(0.0)
    if not planner.swept_footprint_fits(model, robot, t3, g, np.zeros(1), wall)[0]:
        return 'the base at the grasp pose would overlap the wall'
    if not approachable(model, robot, t3, g)[0]:
        return 'no room in front of the wall to turn onto the grasp line'
    return None


def approach_clearance(robot: RobotProfile, arm_angles: list[tuple[float, float]], *,
                       base_clearance_m: float = 0.05, arm_clearance_m: float = 0.01
                       ) -> Callable[[Pose2D], bool]:
    """Whether a base_link pose in the door frame keeps the base rectangle `base_clearance_m`
    and the arm (its elbow and magnet, at each of `arm_angles` = (theta3, theta4)) at least
    `arm_clearance_m` in front of the wall plane y = 0 (the shut door lies in it)."""
    a, h = robot.arm.arm_m, robot.arm.hand_m

    def clear(base: Pose2D) -> bool:
        px, py, phi = robot.platform_pose(base.x_m, base.y_m, base.yaw_rad)
        if float(np.min(robot.footprint(px, py, phi)[..., 1])) < base_clearance_m:
            return False
        for theta3, theta4 in arm_angles:
            arm = phi - theta4
            wy = py - a * math.cos(arm)
            my = wy - h * math.cos(arm - theta3)
            if min(wy, my) < arm_clearance_m:
                return False
        return True
    return clear


def backoff_room_m(model: DoorModel | DrawerModel, robot: RobotProfile, base_in_door: Pose2D,
                   opening: float, wanted_m: float, object_width_m: float, *,
                   clearance_m: float = 0.05, step_m: float = 0.005) -> float:
    """How far (up to `wanted_m`) base_link at `base_in_door` may drive straight ahead with the
    object standing at `opening` (released, it no longer follows the base) while the base
    rectangle keeps `clearance_m` from the wall plane y = 0 and from the door leaf (hinge to
    its free edge, `object_width_m`) or the drawer front (`object_width_m` wide, centred on
    the slide line). Where the base already stands closer than `clearance_m`, it may drive on
    only while it gets no closer."""
    from door_opening_behavior.planner import segment_box_distance_m

    if isinstance(model, DoorModel):
        ends = np.array([[0.0, 0.0], [object_width_m * math.cos(opening),
                                      object_width_m * math.sin(opening)]])
    else:
        ends = np.array([[-object_width_m / 2, opening], [object_width_m / 2, opening]])
    half_l, half_w = robot.footprint_length_m / 2, robot.footprint_width_m / 2

    def clearance(s: float) -> float:
        pose = base_in_door.compose(Pose2D(s, 0.0, 0.0))     # base_link: the footprint centre
        c, sn = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        rel = ends - np.array([pose.x_m, pose.y_m])
        local = np.stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1]],
                         axis=-1)
        lowest_y = pose.y_m - abs(sn) * half_l - abs(c) * half_w
        return min(segment_box_distance_m(local[0], local[1], half_l, half_w), lowest_y)

    allowed = min(clearance_m, clearance(0.0)) - 1e-9
    if allowed <= 0.0 or wanted_m <= 0.0:
        return 0.0
    steps = int(math.floor(wanted_m / step_m + 1e-9))
    for i in range(1, steps + 1):
        if clearance(i * step_m) < allowed:
            return (i - 1) * step_m
    return wanted_m if clearance(wanted_m) >= allowed else steps * step_m


def _turn_radius_m(robot: RobotProfile, clearance_m: float = 0.15) -> float:
    """Radius the robot sweeps turning in place with the arm at home (straight back)."""
    a = robot.arm.arm_m + robot.arm.hand_m
    arm_tip = math.hypot(robot.mount_x_m - a, robot.mount_y_m)
    corner = math.hypot(robot.footprint_length_m / 2, robot.footprint_width_m / 2)
    return max(arm_tip, corner) + clearance_m


# Speeds tried, fastest first, when no start pose succeeds at the configured drive speed (a
# short drawer cannot brake from 1 m/s between the success travel and its end stop; a cabinet
# reachable without scraping the wall succeeds only centimetres before the arm is stretched).
_FALLBACK_SPEEDS_MPS = (0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.15, 0.1, 0.08, 0.06)


def choose_start(model: DoorModel | DrawerModel, robot: RobotProfile,
                 theta3_0_rad: float | None, gamma_rad: float | None, speed_mps: float,
                 accel_mps2: float, *, leaf_width_m: float | None = None,
                 step_rad: float = math.radians(1.0), margin_m: float = 0.03,
                 opening_margin: float | None = None, wall_clearance_m: float = 0.05,
                 slower: bool = True, nearest_gamma_rad: float | None = None) -> GammaChoice:
    """Fill in whichever of theta3_0 / gamma is None over the paper's range [0, 90] deg: the
    fastest predicted time to success under the sequencer's braking rule (`drive_time_s`; the
    success point at least `margin_m` before the end of the straight drive), among start poses
    (planner.success_map / door_sweep_hits_base) whose base stays `wall_clearance_m` in front
    of the wall and clear of the swinging leaf until it stops, preferring those whose predicted
    maximum clears the target by `opening_margin` (planner.plan's 5 deg / 3 cm). Without any
    success at `speed_mps`, slower speeds are tried (`slower`); without any at all, the largest
    opening among collision-free poses. `nearest_gamma_rad`: the successes ranked by how close
    their gamma is to this one instead of by time (the heading nearest an operator's)."""
    from door_opening_behavior import planner

    full = (0.0, math.pi / 2)
    t3r = (theta3_0_rad, theta3_0_rad) if theta3_0_rad is not None else full
    gr = (gamma_rad, gamma_rad) if gamma_rad is not None else full
    free = _in_front_of_wall(wall_clearance_m)
    smap = planner.success_map(model, step_rad, t3r, gr)
    arr = smap.result
    tt, gg = np.meshgrid(smap.theta3_rad, smap.gamma_rad, indexing='ij')
    if opening_margin is None:
        opening_margin = math.radians(5.0) if model.kind == 'door' else 0.03
    robust = arr.max_opening >= model.success_rad + opening_margin
    is_door = isinstance(model, DoorModel)

    def clear(flat: np.ndarray, travel: np.ndarray) -> np.ndarray:
        t3, g, s = tt.ravel()[flat], gg.ravel()[flat], travel.ravel()[flat]
        ok = approachable(model, robot, t3, g)
        ok &= planner.swept_footprint_fits(model, robot, t3, g, s, free)
        if is_door:
            ok &= ~planner.door_sweep_hits_base(model, robot, t3, g, s, leaf_width_m)
        return ok

    def first_clear(order: np.ndarray, travel: np.ndarray) -> int | None:
        for start in range(0, order.size, 512):
            chunk = order[start:start + 512]
            ok = np.flatnonzero(clear(chunk, travel))
            if ok.size:
                return int(chunk[ok[0]])
        return None

    speeds = [speed_mps] + ([v for v in _FALLBACK_SPEEDS_MPS if v < speed_mps] if slower
                            else [])
    for speed in speeds:
        times, stop = drive_time_s(np.where(arr.success, arr.success_travel_m, np.nan),
                                   arr.travel_m - margin_m, speed, accel_mps2, with_stop=True)
        times, stop = times.reshape(tt.shape), stop.reshape(tt.shape)
        for pool in (robust, np.ones(tt.shape, dtype=bool)):
            rank = times if nearest_gamma_rad is None else np.abs(gg - nearest_gamma_rad)
            score = np.where(np.isfinite(times) & pool, rank, np.inf).ravel()
            order = np.argsort(score, kind='stable')
            order = order[np.isfinite(score[order])]
            pick = first_clear(order, stop) if order.size else None
            if pick is not None:
                i = np.unravel_index(pick, tt.shape)
                how = ('fastest to success' if nearest_gamma_rad is None
                       else 'nearest heading to success') + ('' if pool is robust
                                                             else ' (no margin)')
                if speed < speed_mps:
                    how += f' at {speed:.2f} m/s (none at {speed_mps:.2f} m/s)'
                return GammaChoice(float(tt[i]), float(gg[i]), float(times[i]), how, speed)
    order = np.argsort(-np.nan_to_num(arr.max_opening, nan=-np.inf).ravel(), kind='stable')
    pick = first_clear(order, arr.travel_m)
    if pick is None:
        raise ValueError(f'{model!r}: no start pose keeps the base clear of the wall and door')
    i = np.unravel_index(pick, tt.shape)
    return GammaChoice(float(tt[i]), float(gg[i]), math.inf,
                       'largest opening (no start pose succeeds)', speed_mps)


def plan_trial(profile: ObjectProfile, robot: RobotProfile, door_in_odom: Pose2D,
               theta3_0_rad: float | None, gamma_rad: float | None, *,
               speed_mps: float, accel_mps2: float, success_target: float | None = None,
               wrist_pitch_rad: float = 0.0, max_hand_tilt_rad: float = 0.26,
               min_standoff_m: float = 0.5, course_correction: bool | None = False,
               at_grasp: bool = False, magnet_standoff_m: float = 0.0,
               magnet_hold_force_n: float = MAGNET_HOLD_FORCE_N,
               min_reach_slack_m: float = 0.0) -> TrialPlan:
    """The sequencer's plan. `None` for theta3_0/gamma means "planner picks"; for
    success_target, "the profile's criterion" (eq. 9 / 90 deg / 75 % travel).
    `course_correction` adds the course model (its corrected path is planned here, ~0.1 s,
    not on the drive-away's first tick), its speed bounded so the handle's predicted load stays
    under `MAGNET_LOAD_FRACTION` of `magnet_hold_force_n` (load.py); None adds it only where
    `course_correction_helps` (the plan's `course` then says which). `at_grasp`: the robot
    already holds the handle there (`plan_from_grasp`), so nothing about getting there is
    planned or checked (no pre-grasp pose, no re-aiming of the arm, no reachability).
    `magnet_standoff_m`: the arm's grasp angles (`arm_targets`) hold the magnet that far in
    front of the plate (the grasp's guarded search closes the gap). `min_reach_slack_m`: a
    start pose whose arm holds the handle closer than this to its full reach is planned at the
    nearest theta3(0) that leaves it (`reach_slack_theta3`); `asked_theta3_0_rad` keeps the
    asked one.

    `door_in_odom`, theta3_0, gamma and everything in the plan are in the object's own frame
    (hinge.py): for a left hinge the planning and the estimate run on the mirror image, and the
    mirror is applied here, where poses, base motions, joint angles and turns cross over."""
    mirror = hinge_mirror(profile)
    model = model_for(profile, robot.arm)
    robot = mirror.robot(robot)
    theta3_0_rad = None if theta3_0_rad is None else mirror.angle(theta3_0_rad)
    gamma_rad = None if gamma_rad is None else mirror.angle(gamma_rad)
    planned_by = 'parameters'
    drive_speed = speed_mps
    if theta3_0_rad is None or gamma_rad is None:
        choice = choose_start(model, robot, theta3_0_rad, gamma_rad, speed_mps, accel_mps2,
                              leaf_width_m=profile.leaf_width_m)
        theta3_0_rad, gamma_rad, drive_speed = (choice.theta3_0_rad, choice.gamma_rad,
                                                choice.speed_mps)
        planned_by = f'planner ({choice.how}, predicted {choice.predicted_time_s:.2f} s)'
    asked_theta3 = None
    if not at_grasp and min_reach_slack_m > 0.0:
        bent = reach_slack_theta3(model, robot, theta3_0_rad, gamma_rad, min_reach_slack_m)
        if bent != theta3_0_rad:
            planned_by += (f'; theta3_0 {math.degrees(mirror.angle(theta3_0_rad)):.1f} deg '
                           f'asked, planned at {math.degrees(mirror.angle(bent)):.1f} deg: the '
                           f'arm would hold the handle within {min_reach_slack_m * 1e3:.0f} mm '
                           'of its full reach, where the approach cannot stop reliably')
            asked_theta3, theta3_0_rad = mirror.angle(theta3_0_rad), bent
    unreachable = None if at_grasp else unreachable_reason(model, robot, theta3_0_rad, gamma_rad)
    if unreachable:
        raise ValueError(f'start pose theta3_0 {math.degrees(mirror.angle(theta3_0_rad)):.1f} '
                         f'deg, gamma {math.degrees(mirror.angle(gamma_rad)):.1f} deg cannot '
                         f'be reached: {unreachable}')
    target = model.success_rad if success_target is None else float(success_target)
    pred = model.predict_straight(theta3_0_rad, gamma_rad)
    estimator = DoorEstimator(model, robot, theta3_0_rad, gamma_rad)
    grasp_pose = door_in_odom.compose(mirror.pose(estimator.grasp_base))
    standoff = pre_grasp_standoff_m(robot, estimator.grasp_base, min_m=min_standoff_m)
    pre_grasp = grasp_pose.compose(Pose2D(standoff, 0.0, 0.0))
    end_m = pred.travel_m
    if course_correction is None:
        course_correction, why = course_correction_helps(
            profile, model, robot, theta3_0_rad, gamma_rad, target, drive_speed, accel_mps2)
        planned_by += f'; {why}'

    def travel_ok(travel_m: float) -> bool:
        return travel_m <= end_m

    arm = mirror.joints(paper_to_joints(theta3_0_rad, gamma_rad - theta3_0_rad))
    arm['wrist_pitch_joint'] = wrist_pitch_rad
    nominal = (theta3_0_rad, gamma_rad - theta3_0_rad)

    def canonical_offset(plate_offset_m: tuple[float, float]) -> tuple[float, float]:
        return mirror.sign * plate_offset_m[0], plate_offset_m[1]

    def arm_targets_at(base_in_odom: Pose2D, plate_offset_m: tuple[float, float] = (0.0, 0.0)
                       ) -> dict[str, float] | None:
        base_in_door = mirror.pose(base_in_odom.relative_to(door_in_odom))
        sol = grasp_arm_angles(model, robot, base_in_door, nominal, max_hand_tilt_rad,
                               canonical_offset(plate_offset_m))
        return None if sol is None else mirror.joints(paper_to_joints(sol[0], sol[1]))

    def straight_end_at(base_in_odom: Pose2D, plate_offset_m: tuple[float, float] = (0.0, 0.0)
                        ) -> float:
        base_in_door = mirror.pose(base_in_odom.relative_to(door_in_odom))
        return straight_end_from_grasp(model, robot, theta3_0_rad, gamma_rad, base_in_door,
                                       max_hand_tilt_rad, canonical_offset(plate_offset_m))

    if magnet_standoff_m > 0.0 and not at_grasp:
        arm.update(arm_targets_at(grasp_pose, (0.0, -magnet_standoff_m)) or {})

    canonical_clear = approach_clearance(robot, [(0.0, 0.0), (nominal[0] / 2, nominal[1] / 2),
                                                 nominal])

    def approach_clear(base_in_odom: Pose2D) -> bool:
        return canonical_clear(mirror.pose(base_in_odom.relative_to(door_in_odom)))

    def estimate(motion: Pose2D) -> DoorEstimate | None:
        est = estimator.estimate(mirror.motion(motion))
        return None if est is None else DoorEstimate(est.opening, mirror.joints(est.joints))

    object_width_m = (profile.leaf_width_m if isinstance(model, DoorModel)
                      else profile.front_width_m)

    def backoff_room(motion: Pose2D, opening: float, wanted_m: float) -> float:
        base_in_door = estimator.grasp_base.compose(mirror.motion(motion))
        return backoff_room_m(model, robot, base_in_door, opening, wanted_m, object_width_m)

    drive_path = (grasp_pose, grasp_pose.compose(Pose2D(end_m, 0.0, 0.0)))
    course = None
    if course_correction:
        canonical_course, corrected = course_model(
            model, robot, estimator, load=ObjectLoad.of(profile),
            force_limit_n=MAGNET_LOAD_FRACTION * magnet_hold_force_n, speed_mps=drive_speed,
            accel_mps2=accel_mps2, leaf_width_m=profile.leaf_width_m,
            corrected=guarded_drive(profile, robot, theta3_0_rad, gamma_rad))
        drive_path = tuple(
            door_in_odom.compose(mirror.pose(Pose2D(*robot.base_pose(x, y, phi))))
            for x, y, phi in corrected.path[:, 1:4])

        def course(motion: Pose2D, path_m: float) -> CourseStep:
            step = canonical_course(mirror.motion(motion), path_m)
            return dataclasses.replace(step, curvature_per_m=mirror.angle(step.curvature_per_m))

    unit = 'm' if model.kind == 'drawer' else 'rad'
    return TrialPlan(
        object_name=profile.name, opening_unit=unit, theta3_0_rad=mirror.angle(theta3_0_rad),
        gamma_rad=mirror.angle(gamma_rad), grasp_pose=grasp_pose, arm_targets=arm,
        success_target=target, estimate=estimate, travel_ok=travel_ok, straight_end_m=end_m,
        straight_end_at=straight_end_at,
        predicted_max_opening=pred.max_opening,
        predicted_success=bool(pred.max_opening >= target - 1e-12),
        planned_by=planned_by, limit_reason=f'{pred.limit} after {pred.travel_m:.3f} m',
        asked_theta3_0_rad=asked_theta3,
        arm_targets_at=None if at_grasp else arm_targets_at,
        pre_grasp_pose=None if at_grasp else pre_grasp, drive_speed_mps=drive_speed,
        approach_clear=None if at_grasp else approach_clear,
        course=course, drive_path=drive_path, backoff_room=backoff_room)


def straight_in_time(model: DoorModel | DrawerModel, theta3_0_rad: float, gamma_rad: float,
                     target: float, speed_mps: float, accel_mps2: float) -> bool:
    """Whether the straight drive is predicted to reach `target` and to get there under the
    sequencer's braking rule (`drive_time_s`) at `speed_mps`, not only kinematically.
    Right-hinged frame."""
    model = copy.copy(model)
    model.success_rad = target
    return _reaches_in_time(model.predict_straight(theta3_0_rad, gamma_rad), speed_mps,
                            accel_mps2)


def _reaches_in_time(pred: Prediction, speed_mps: float, accel_mps2: float) -> bool:
    """`straight_in_time` for a prediction already made against the trial's target."""
    return bool(pred.success) and bool(np.isfinite(
        drive_time_s(pred.success_travel_m, pred.travel_m, speed_mps, accel_mps2)[0]))


def course_correction_helps(profile: ObjectProfile, model: DoorModel | DrawerModel,
                            robot: RobotProfile, theta3_0_rad: float, gamma_rad: float,
                            target: float, speed_mps: float, accel_mps2: float
                            ) -> tuple[bool, str]:
    """(whether to course-correct, why): only where the straight drive is not predicted to
    reach `target` in time and the guarded corrected drive (`guarded_drive`, what door_opener
    drives) is predicted to open further than it. The greedy corrector is no better than the
    straight line everywhere: from a pose the straight drive opens wide it may turn toward the
    larger prediction into the leaf's sweep and be boxed in there. Right-hinged frame."""
    if straight_in_time(model, theta3_0_rad, gamma_rad, target, speed_mps, accel_mps2):
        return False, 'driven straight: that is predicted to reach the target'
    straight = model.predict_straight(theta3_0_rad, gamma_rad).max_opening
    corrected = guarded_drive(profile, robot, theta3_0_rad, gamma_rad).max_opening
    unit = 'm' if model.kind == 'drawer' else 'rad'
    versus = f'{_opening_text(corrected, unit)} against {_opening_text(straight, unit)} straight'
    if corrected > straight + 1e-9:
        return True, f'course-corrected: predicted to open {versus}'
    return False, f'driven straight: the course-corrected drive is predicted to open {versus}'


def reach_slack_m(robot: RobotProfile, theta3_rad: float) -> float:
    """How far inside its full reach the arm holds the magnet at wrist angle theta3 (0 at
    theta3 = 0, the arm stretched)."""
    a, h = robot.arm.arm_m, robot.arm.hand_m
    return a + h - math.sqrt(max(0.0, a * a + h * h + 2.0 * a * h * math.cos(theta3_rad)))


def reach_slack_theta3(model: DoorModel | DrawerModel, robot: RobotProfile, theta3_0_rad: float,
                       gamma_rad: float, min_slack_m: float) -> float:
    """theta3(0) itself if the arm holds the handle at least `min_slack_m` inside its reach;
    otherwise the nearest wrist angle that does, on theta3(0)'s side (from a stretched 0, on
    the side whose straight drive is predicted to open further), where the base can reach it.

    Near a stretched arm the reach hardly changes with theta3 (by a h theta3^2 / 2 (a + h)): an
    approach that stops a few millimetres further out than planned leaves the plate beyond the
    arm and the magnet's pull-in, and no search of the arm's reaches it.
    """
    if reach_slack_m(robot, theta3_0_rad) >= min_slack_m - 1e-12:
        return theta3_0_rad
    a, h = robot.arm.arm_m, robot.arm.hand_m
    reach = a + h - min_slack_m
    bend = math.acos(max(-1.0, min(1.0, (reach * reach - a * a - h * h) / (2.0 * a * h))))
    sides = (1.0, -1.0) if theta3_0_rad == 0.0 else (math.copysign(1.0, theta3_0_rad),)
    options = [side * bend for side in sides
               if unreachable_reason(model, robot, side * bend, gamma_rad) is None]
    if not options:
        return theta3_0_rad
    return max(options, key=lambda t: model.predict_straight(t, gamma_rad).max_opening)


def course_guards(model: DoorModel | DrawerModel, robot: RobotProfile,
                  leaf_width_m: float | None) -> dict:
    """The corrected drive's guards (corrected.py): braking room along each heading, and the
    base footprint clear of the wall plane and (a door's) leaf; keyword arguments of
    `CourseCorrector` and `corrected_drive`."""
    leaf = None if model.kind != 'door' else (leaf_width_m or model.radius_m + 0.05)
    return dict(max_curvature_per_m=COURSE_CURVATURE_PER_M,
                mount_m=(robot.mount_x_m, robot.mount_y_m), room_m=COURSE_ROOM_M,
                free_space=FreeSpace(robot, COURSE_WALL_CLEARANCE_M, leaf,
                                     COURSE_LEAF_CLEARANCE_M),
                reach_margin_m=COURSE_REACH_MARGIN_M)


@functools.lru_cache(maxsize=32)
def guarded_drive(profile: ObjectProfile, robot: RobotProfile, theta3_0_rad: float,
                   gamma_rad: float) -> CorrectedResult:
    """The guarded model's corrected drive from a grasp (about a second): kept, so that the
    start request's fresh plan around the pose planned at start-up does not starve the node's
    callbacks."""
    model = model_for(profile, robot.arm)
    return corrected_drive(model, theta3_0_rad, gamma_rad, math.inf,
                           **course_guards(model, robot, profile.leaf_width_m))


def course_model(model: DoorModel | DrawerModel, robot: RobotProfile,
                 estimator: DoorEstimator, *, load: ObjectLoad | None = None,
                 force_limit_n: float = math.inf, speed_mps: float = 1.0,
                 accel_mps2: float = 1.0, leaf_width_m: float | None = None,
                 corrected: CorrectedResult | None = None):
    """The sequencer's course callable for one trial and the model's corrected drive from the
    grasp (`corrected`, if already planned). The callable answers the corrector's next turn
    from the estimator's latest state, the straight room it leaves along that heading (the
    drive plans its speed from it, as the straight drive does from its own end) and the speed
    that keeps the magnet's predicted load (`load`, on the planned path and on the turn the base
    is on) under `force_limit_n`, slower near the reach margin.

    It steers for the largest predicted opening, not the soonest target: the soonest path runs
    along the arm's reach, leaving no room to brake; this one keeps the workspace ahead (the
    door's stop ends it) and passes the target on the way. The arm sits behind the point the
    skid-steer base turns about, so a turn also swings it sideways (`mount_m`).
    """
    guards = course_guards(model, robot, leaf_width_m)
    mount = guards['mount_m']
    corrector = CourseCorrector(model, math.inf, **guards)
    if corrected is None:
        corrected = corrected_drive(model, estimator.theta3_0_rad, estimator.gamma_rad,
                                    math.inf, **guards)
    profile = limits = None
    if load is not None and math.isfinite(force_limit_n):
        profile = corrected_path_profile(model, robot, corrected.path)
        limits = speed_limits_mps(load, profile, force_limit_n, accel_mps2, speed_mps)

    def course(motion: Pose2D, path_m: float) -> CourseStep:
        # `motion` may be ahead of the estimate (odometry extrapolated over its age): the state
        # there, by continuity from the estimate, without moving the estimate on
        x, y, phi = estimator.platform_in_door(motion)
        sol = model.inverse(x, y, phi, near=estimator.state)
        if sol is None:
            return CourseStep(0.0, 0.0, 'arm workspace ahead of the odometry (corrected drive)',
                              0.0)
        opening, theta3 = sol[0], sol[1]
        choice = corrector.choose(opening, theta3, phi)
        speed = turn_accel = math.inf
        if limits is not None and limits.size:
            speed = float(np.interp(path_m + _LOAD_LOOKAHEAD_M, profile.travel_m, limits))
        # near the reach margin the corrector's turn may flip from one limit to the other:
        # slowly, so that the flip's swing of the arm mount stays small
        near = (model.workspace_margin_m(x, y) - COURSE_REACH_MARGIN_M) / COURSE_SLOW_BAND_M
        slow = min(speed_mps, COURSE_SLOW_SPEED_MPS)
        speed = min(speed, slow + (speed_mps - slow) * min(1.0, max(0.0, near)))
        # the corrector turns onto its heading over one re-planning step of travel
        curvature = wrap_angle(choice.heading_rad - phi) / corrector.replan_step_m
        if load is not None and math.isfinite(force_limit_n):
            # and the load of the turn it is on now, a braking distance ahead
            ahead = ahead_profile(model, robot, x, y, phi, max(-guards['max_curvature_per_m'],
                                  min(guards['max_curvature_per_m'], curvature)), opening,
                                  theta3, max(0.1, speed_mps * speed_mps / (2.0 * accel_mps2)))
            if ahead is not None:
                speed = min(speed, float(speed_limits_mps(load, ahead, force_limit_n,
                                                          accel_mps2, speed_mps)[0]))
            # and a turn ramped no faster than the load allows where the base is
            turn_accel = turn_accel_limit_radps2(
                load, turn_coupling_per_radps2(model, mount, x, y, phi, opening),
                arm_lever_m(model, x, y, opening), force_limit_n)
        return CourseStep(curvature, max(0.0, choice.room_m), f'{choice.limit} (corrected drive)',
                          speed, turn_accel)
    return course, corrected


# The speed limit is read this far ahead of the base (it answers a tick and its lag late).
_LOAD_LOOKAHEAD_M = 0.05


# -- the operator's start: robot placed and handle grasped by hand --------------------------------

def _grasp_angles(theta4_rad: float, theta3_rad: float) -> tuple[float, float]:
    """(theta3(0), gamma) in the door's own frame for an arm at these joint angles on the shut
    handle: the platform heading is theta1 + theta3 + theta4 with theta1 = 0."""
    return wrap_angle(theta3_rad), wrap_angle(theta3_rad + theta4_rad)


def door_pose_from_grasp(profile: ObjectProfile, robot: RobotProfile, base_in_odom: Pose2D,
                         theta4_rad: float, theta3_rad: float) -> Pose2D:
    """The pose in odom of the shut door's own frame (hinge axis; a drawer's closed front on
    its slide line) whose handle plate the magnet is on: base_link at `base_in_odom`, the arm
    at theta4 (`base_yaw_joint`) and theta3 (`wrist_yaw_joint`).

    The magnet face flush on the plate puts the hand along the door's normal (theta2 = 0, no
    tilt), so the chain base -> theta4 axis -> theta3 axis -> magnet gives the plate's position
    and the door plane's direction; the profile's radius and knob (and hinge side) put the hinge
    behind the plate. That grasp is the kinematics' start pose at theta3(0) = theta3, gamma =
    theta3 + theta4, so this is the inverse of `plan_trial`'s grasp pose.
    """
    values = (base_in_odom.x_m, base_in_odom.y_m, base_in_odom.yaw_rad, theta4_rad, theta3_rad)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'the grasp needs finite base pose and joint angles, got {values}')
    theta3_0, gamma = _grasp_angles(theta4_rad, theta3_rad)
    mirror = hinge_mirror(profile)
    model = model_for(profile, robot.arm)
    x, y, phi = model.start_pose(mirror.angle(theta3_0), mirror.angle(gamma))
    base_in_door = mirror.pose(Pose2D(*mirror.robot(robot).base_pose(x, y, phi)))
    return base_in_odom.compose(base_in_door.inverse())


@dataclass(frozen=True)
class GraspStart:
    """A trial from the operator's grasp: the door pose inferred from it, the plan from there,
    and why its drive cannot succeed (the trial must then not start), else None."""

    door_in_odom: Pose2D
    plan: TrialPlan
    refusal: str | None


def plan_from_grasp(profile: ObjectProfile, robot: RobotProfile, base_in_odom: Pose2D,
                    joints: Mapping[str, float], *, speed_mps: float, accel_mps2: float,
                    success_target: float | None = None, wrist_pitch_rad: float = 0.0,
                    course_correction: bool | None = False,
                    magnet_hold_force_n: float = MAGNET_HOLD_FORCE_N) -> GraspStart:
    """The trial from where the operator left the robot holding the shut handle: base_link at
    `base_in_odom` (its odometry now), the arm at `joints` (/joint_states now). theta3(0) is
    the measured wrist angle and gamma the base's heading relative to the inferred door; the
    drive runs along the base's current heading (or course-corrected from it; None: where
    `course_correction_helps`, as `plan_trial`). ValueError when
    the joints are unknown (a clutch open, or not homed)."""
    theta4 = joints.get(THETA4_JOINT, math.nan)
    theta3 = joints.get(THETA3_JOINT, math.nan)
    unknown = [n for n, v in ((THETA4_JOINT, theta4), (THETA3_JOINT, theta3))
               if v is None or not math.isfinite(v)]
    if unknown:
        raise ValueError(f'arm joint angles unknown ({", ".join(unknown)}): a clutch open, or '
                         'the arm not homed')
    door = door_pose_from_grasp(profile, robot, base_in_odom, theta4, theta3)
    theta3_0, gamma = _grasp_angles(theta4, theta3)
    pitch = joints.get(PITCH_JOINT)
    if pitch is None or not math.isfinite(pitch):
        pitch = wrist_pitch_rad
    plan = plan_trial(profile, robot, door, theta3_0, gamma, speed_mps=speed_mps,
                      accel_mps2=accel_mps2, success_target=success_target,
                      wrist_pitch_rad=pitch, course_correction=course_correction,
                      at_grasp=True, magnet_hold_force_n=magnet_hold_force_n)
    plan = dataclasses.replace(
        plan, arm_targets={THETA4_JOINT: theta4, THETA3_JOINT: theta3, PITCH_JOINT: pitch},
        planned_by=(f'operator grasp (theta3(0) measured; gamma from the door inferred at x '
                    f'{door.x_m:.3f} m, y {door.y_m:.3f} m, yaw '
                    f'{math.degrees(door.yaw_rad):.1f} deg in odom)'
                    + plan.planned_by.removeprefix('parameters')))
    refusal = _grasp_refusal(profile, robot, plan, plan.course is not None, speed_mps,
                             accel_mps2)
    return GraspStart(door, plan, refusal)


def _opening_text(value: float, unit: str) -> str:
    return f'{math.degrees(value):.1f} deg' if unit == 'rad' else f'{value:.3f} m'


def _grasp_refusal(profile: ObjectProfile, robot: RobotProfile, plan: TrialPlan,
                   course_correction: bool, speed_mps: float, accel_mps2: float) -> str | None:
    """Why the drive from this grasp is predicted to fall short of the target, with what would
    succeed instead; None when it is predicted to succeed. The straight drive must reach the
    target under the sequencer's braking rule (`drive_time_s`), not only kinematically."""
    mirror = hinge_mirror(profile)
    model = copy.copy(model_for(profile, robot.arm))
    model.success_rad = plan.success_target          # the trial's target, for the advice too
    robot = mirror.robot(robot)
    theta3_0, gamma = mirror.angle(plan.theta3_0_rad), mirror.angle(plan.gamma_rad)
    pred = model.predict_straight(theta3_0, gamma)

    def in_time(speed: float) -> bool:
        return _reaches_in_time(pred, speed, accel_mps2)   # `model` has the trial's target

    unit = plan.opening_unit
    drive = (f'the straight drive from this grasp (theta3(0) '
             f'{math.degrees(plan.theta3_0_rad):.1f} deg, gamma '
             f'{math.degrees(plan.gamma_rad):.1f} deg)')
    advice = []
    if pred.success and (course_correction or in_time(speed_mps)):
        return None
    if pred.success:
        why = (f'{drive} reaches the target {_opening_text(plan.success_target, unit)} only '
               f'{pred.success_travel_m:.3f} m into its {pred.travel_m:.3f} m ({pred.limit}): '
               f'too late to stop inside the arm workspace from drive_speed_mps '
               f'{speed_mps:.2f} at {accel_mps2:.2f} m/s^2')
        slower = next((v for v in _FALLBACK_SPEEDS_MPS if v < speed_mps and in_time(v)), None)
        if slower is not None:
            advice.append(f'drive_speed_mps {slower:.2f} is predicted to succeed from this grasp')
    else:
        why = (f'{drive} is predicted to open {_opening_text(pred.max_opening, unit)}, short of '
               f'the target {_opening_text(plan.success_target, unit)} ({plan.limit_reason})')
        corrected = guarded_drive(profile, robot, theta3_0, gamma)
        corrected_success = corrected.max_opening >= plan.success_target - 1e-9
        if course_correction and corrected_success:
            return None
        if course_correction:
            why += (f', and the course-corrected one '
                    f'{_opening_text(corrected.max_opening, unit)} ({corrected.limit} after '
                    f'{corrected.travel_m:.3f} m)')
        elif corrected_success:
            advice.append('course_correction on is predicted to succeed from this grasp')
    advice.insert(0, _heading_advice(model, robot, profile, theta3_0, gamma, speed_mps,
                                     accel_mps2))
    return f'{why}; not started. Instead: ' + '; or '.join(advice)


def _heading_advice(model: DoorModel | DrawerModel, robot: RobotProfile, profile: ObjectProfile,
                    theta3_0: float, gamma: float, speed_mps: float, accel_mps2: float) -> str:
    """The heading nearest this one that is predicted to succeed with this theta3(0), clear of
    the wall and the leaf (`choose_start`), or the planner's start pose when none is. `model`,
    `robot`, theta3_0 and gamma are the right-hinged frame's."""
    mirror = hinge_mirror(profile)
    unit = 'm' if model.kind == 'drawer' else 'rad'

    def choose(theta3: float | None, near: float | None) -> GammaChoice | None:
        try:
            choice = choose_start(model, robot, theta3, None, speed_mps, accel_mps2,
                                  leaf_width_m=profile.leaf_width_m, nearest_gamma_rad=near)
        except ValueError:
            return None
        return choice if math.isfinite(choice.predicted_time_s) else None

    def at_speed(choice: GammaChoice) -> str:
        return (f' at drive_speed_mps {choice.speed_mps:.2f}' if choice.speed_mps < speed_mps
                else '')

    choice = choose(theta3_0, gamma)
    if choice is not None:
        turn = math.degrees(choice.gamma_rad - gamma)
        pred = model.predict_straight(theta3_0, choice.gamma_rad)
        return (f'gamma {math.degrees(mirror.angle(choice.gamma_rad)):.1f} deg would succeed '
                f'with this theta3(0){at_speed(choice)} (predicted '
                f'{_opening_text(pred.max_opening, unit)}): the base turned {abs(turn):.1f} deg '
                f'{"toward" if turn > 0 else "away from"} the hinge about the arm\'s theta4 '
                'axis')
    best = choose(None, None)
    if best is None:
        return 'no start pose is predicted to succeed on this object'
    return (f'no heading succeeds with this theta3(0); the planner\'s start pose is theta3(0) '
            f'{math.degrees(mirror.angle(best.theta3_0_rad)):.1f} deg, gamma '
            f'{math.degrees(mirror.angle(best.gamma_rad)):.1f} deg{at_speed(best)}')
