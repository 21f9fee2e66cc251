"""Door opening estimated from base odometry through the kinematics, and the trial plan.

While the clutches are open the arm's encoders (on the motor side) see nothing, so the only
measurement of the door is where the base is. With the grasp rigid (theta2 = 0) the chain
hinge -> handle -> wrist -> platform is closed, and the platform pose fixes theta1 by the
inverse kinematics (eqs. 5-8). We use odometry *relative to the grasp*: the base motion since
the drive-away started is composed with the nominal grasp pose in the door frame, so the estimate
starts at exactly 0 (door shut) whatever error the approach left in the odom frame.

`plan_trial` turns parameters (object, door pose in odom, theta3_0, gamma or auto) into the
sequencer's `TrialPlan`: the grasp pose, arm targets, the success target, the estimate callable
and where the straight drive must stop to keep the arm in its workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from door_opening_behavior.approach import Pose2D, wrap_angle
from door_opening_behavior.conversions import paper_to_joints
from door_opening_behavior.kinematics import (
    DoorModel,
    DrawerModel,
    ObjectProfile,
    RobotProfile,
)
from door_opening_behavior.sequencer import DoorEstimate, TrialPlan

# A jump of the estimate larger than this between ticks means the IK switched branch or the
# pose went through a singularity: the estimate is no longer trustworthy.
_MAX_STEP_RAD = 0.35
# A stretched arm may fall this short of the plate: the magnet pulls in over about a centimetre.
_REACH_SLACK_M = 0.005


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
                     near: tuple[float, float], max_tilt_rad: float
                     ) -> tuple[float, float, float] | None:
    """(theta3, theta4, hand tilt) that put the magnet on the (shut) handle from this base pose.

    Two links (a: theta4 -> theta3 axis, h: theta3 axis -> magnet) from the platform point to the
    plate: of the two elbow solutions the one nearest `near` = (theta3, theta4). The hand then
    meets the plate tilted by the returned angle from the door normal (0 at the nominal pose);
    None if the plate is out of reach or the tilt exceeds `max_tilt_rad`.
    """
    px, py, phi = robot.platform_pose(base_in_door.x_m, base_in_door.y_m, base_in_door.yaw_rad)
    a, h = model.arm.arm_m, model.arm.hand_m
    mx = model.radius_m if model.kind == 'door' else 0.0
    my = model.knob_m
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


def pre_grasp_standoff_m(robot: RobotProfile, grasp_base_in_door: Pose2D, *,
                         min_m: float = 0.5, max_m: float = 3.0,
                         clearance_m: float = 0.15) -> float:
    """How far in front of the grasp pose (along its heading) the approach turns and brings
    the arm out: far enough that the base with the arm at home (straight back) can spin in
    place without reaching the wall plane y = 0, within [min_m, max_m]."""
    a = robot.arm.arm_m + robot.arm.hand_m
    arm_tip = math.hypot(robot.mount_x_m - a, robot.mount_y_m)
    corner = math.hypot(robot.footprint_length_m / 2, robot.footprint_width_m / 2)
    radius = max(arm_tip, corner) + clearance_m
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


def drive_time_s(target_m: np.ndarray, end_m: np.ndarray, speed_mps: float,
                 accel_mps2: float, reaction_s: float = 0.25, dt_s: float = 0.02,
                 max_s: float = 20.0) -> np.ndarray:
    """Time to reach `target_m` under the sequencer's drive rule, for arrays of candidates:
    accelerate at `accel_mps2` up to `speed_mps`; brake at the same rate from the moment
    s + v^2/2a + v*reaction > end (its look-ahead plus the base response). inf if never.
    Simulated on the sequencer's tick, vectorised over the candidates."""
    target, end = np.broadcast_arrays(np.atleast_1d(np.asarray(target_m, dtype=float)),
                                      np.atleast_1d(np.asarray(end_m, dtype=float)))
    s = np.zeros(target.shape)
    v = np.zeros(target.shape)
    braking = np.zeros(target.shape, dtype=bool)
    hit = np.where(np.isfinite(target) & (target <= 0.0), 0.0, np.inf)
    live = np.isfinite(target) & np.isfinite(end)
    a = accel_mps2
    for k in range(int(max_s / dt_s)):
        braking |= s + v * v / (2.0 * a) + v * reaction_s > end
        v = np.where(braking, np.maximum(v - a * dt_s, 0.0), np.minimum(v + a * dt_s,
                                                                        speed_mps))
        s = s + v * dt_s
        hit = np.where(live & np.isinf(hit) & (s >= target), (k + 1) * dt_s, hit)
        if not np.any(live & np.isinf(hit) & ~(braking & (v <= 0.0))):
            break
    return hit


def choose_start(model: DoorModel | DrawerModel, theta3_0_rad: float | None,
                 gamma_rad: float | None, speed_mps: float, accel_mps2: float,
                 step_rad: float = math.radians(1.0), margin_m: float = 0.03) -> GammaChoice:
    """Fill in whichever of theta3_0 / gamma is None: fastest predicted time to success over a
    grid of the paper's range [0, 90] deg; without any success, the largest opening.

    Times follow the sequencer's braking rule (`drive_time_s`), with the success point at
    least `margin_m` before the end of the straight drive (odometry error)."""
    grid = np.arange(0.0, math.pi / 2 + 1e-9, step_rad)
    t3 = np.array([theta3_0_rad]) if theta3_0_rad is not None else grid
    g = np.array([gamma_rad]) if gamma_rad is not None else grid
    t3g, gg = np.meshgrid(t3, g, indexing='ij')
    arr = model.straight_arrays(t3g, gg)
    times = drive_time_s(np.where(arr.success, arr.success_travel_m, np.nan),
                         arr.travel_m - margin_m, speed_mps, accel_mps2).reshape(t3g.shape)
    if np.any(np.isfinite(times)):
        i = np.unravel_index(int(np.nanargmin(np.where(np.isfinite(times), times, np.nan))),
                             t3g.shape)
        return GammaChoice(float(t3g[i]), float(gg[i]), float(times[i]), 'fastest to success')
    i = np.unravel_index(int(np.argmax(arr.max_opening)), t3g.shape)
    return GammaChoice(float(t3g[i]), float(gg[i]), math.inf,
                       'largest opening (no start pose succeeds)')


def _issue5_planner(model, theta3_0_rad, gamma_rad, speed_mps, accel_mps2):
    """planner.plan(objective='time'), kept only if its pick is reachable under the
    sequencer's braking rule (its shortest drive to success may sit right at the workspace
    edge, where braking in time would stop short); else None."""
    from door_opening_behavior import planner

    full = (0.0, math.pi / 2)
    t3r = (theta3_0_rad, theta3_0_rad) if theta3_0_rad is not None else full
    gr = (gamma_rad, gamma_rad) if gamma_rad is not None else full
    pick = planner.plan(model, 'time', theta3_range=t3r, gamma_range=gr)
    if pick is None or not pick.prediction.success:
        return None
    pred = pick.prediction
    t = float(drive_time_s(pred.success_travel_m, pred.travel_m - 0.03, speed_mps,
                           accel_mps2)[0])
    if not math.isfinite(t):
        return None
    return (pick.theta3_0_rad, pick.gamma_rad,
            f'planner.plan(time) (predicted {t:.2f} s to success)')


def plan_trial(profile: ObjectProfile, robot: RobotProfile, door_in_odom: Pose2D,
               theta3_0_rad: float | None, gamma_rad: float | None, *,
               speed_mps: float, accel_mps2: float, success_target: float | None = None,
               wrist_pitch_rad: float = 0.0, max_hand_tilt_rad: float = 0.26,
               min_standoff_m: float = 0.5) -> TrialPlan:
    """The sequencer's plan. `None` for theta3_0/gamma means "planner picks"; for
    success_target, "the profile's criterion" (eq. 9 / 90 deg / 75 % travel)."""
    if str(profile.extra.get('hinge_side', 'right')) != 'right':
        raise ValueError(f'{profile.name}: only right-hinged objects are modelled '
                         '(mirror the door frame for a left hinge)')
    model = profile.model(robot.arm)
    planned_by = 'parameters'
    if theta3_0_rad is None or gamma_rad is None:
        picked = _issue5_planner(model, theta3_0_rad, gamma_rad, speed_mps, accel_mps2)
        if picked is None:
            choice = choose_start(model, theta3_0_rad, gamma_rad, speed_mps, accel_mps2)
            picked = (choice.theta3_0_rad, choice.gamma_rad,
                      f'planner ({choice.how}, predicted {choice.predicted_time_s:.2f} s)')
        theta3_0_rad, gamma_rad, planned_by = picked
    target = model.success_rad if success_target is None else float(success_target)
    pred = model.predict_straight(theta3_0_rad, gamma_rad)
    estimator = DoorEstimator(model, robot, theta3_0_rad, gamma_rad)
    grasp_pose = door_in_odom.compose(estimator.grasp_base)
    standoff = pre_grasp_standoff_m(robot, estimator.grasp_base, min_m=min_standoff_m)
    pre_grasp = grasp_pose.compose(Pose2D(standoff, 0.0, 0.0))
    end_m = pred.travel_m

    def travel_ok(travel_m: float) -> bool:
        return travel_m <= end_m

    arm = paper_to_joints(theta3_0_rad, gamma_rad - theta3_0_rad)
    arm['wrist_pitch_joint'] = wrist_pitch_rad
    nominal = (theta3_0_rad, gamma_rad - theta3_0_rad)

    def arm_targets_at(base_in_odom: Pose2D) -> dict[str, float] | None:
        sol = grasp_arm_angles(model, robot, base_in_odom.relative_to(door_in_odom), nominal,
                               max_hand_tilt_rad)
        return None if sol is None else paper_to_joints(sol[0], sol[1])
    unit = 'm' if model.kind == 'drawer' else 'rad'
    return TrialPlan(
        object_name=profile.name, opening_unit=unit, theta3_0_rad=theta3_0_rad,
        gamma_rad=gamma_rad, grasp_pose=grasp_pose, arm_targets=arm, success_target=target,
        estimate=estimator.estimate, travel_ok=travel_ok,
        predicted_max_opening=pred.max_opening,
        predicted_success=bool(pred.max_opening >= target - 1e-12),
        planned_by=planned_by, limit_reason=f'{pred.limit} after {pred.travel_m:.3f} m',
        arm_targets_at=arm_targets_at, pre_grasp_pose=pre_grasp)
