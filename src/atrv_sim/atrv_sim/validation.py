"""The paper's Section IV.B experiment on the MuJoCo world, without ROS.

`straight_pull` puts the robot at a start pose (theta3(0), gamma), grasps the handle, opens the
clutches and drives the base slowly along a straight line until the magnet breaks away (the arm
stretched out), the base stalls (robot-door collision) or the drive is long enough. The opening
reported for comparison with the kinematics is the largest one reached while still attached (the
paper measured at the time of maximum displacement for the same reason: afterwards the door's
own momentum adds to it); the largest overall is reported too.

`reference_opening` is a small independent planar reference (circle intersection along the
path, continuity branch) used to cross-check the world and the kinematics module alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from atrv_sim.world import (
    CLUTCHED_JOINTS,
    ObjectProfile,
    PhysicsConfig,
    RobotGeometry,
    World,
    grasp_start_pose,
)


@dataclass
class PullResult:
    theta3_rad: float
    gamma_rad: float
    max_opening_attached: float      # rad (door) or m (drawer)
    max_opening: float               # including what momentum added after release
    travel_m: float
    end_reason: str                  # breakaway, stall, travel, timeout, no_grasp
    collisions: set[tuple[str, str]] = field(default_factory=set)
    start_collision: bool = False
    peak_grasp_force_n: float = 0.0

    @property
    def door_collision(self) -> bool:
        return any(part in ('door', 'drawer') for part, _robot in self.collisions)


def straight_pull(robot: RobotGeometry, obj: ObjectProfile, theta3_rad: float, gamma_rad: float,
                  *, speed_mps: float = 0.05, accel_mps2: float = 0.2, max_travel_m: float = 5.0,
                  settle_s: float = 1.5, physics: PhysicsConfig | None = None,
                  world: World | None = None) -> PullResult:
    """Run one trial as fast as the machine allows (no pacing)."""
    start = grasp_start_pose(robot, obj, theta3_rad, gamma_rad)
    if world is None:
        world = World(robot, obj, physics, start=start)
    else:
        world.reset(start, 0.0)
    result = PullResult(theta3_rad, gamma_rad, 0.0, 0.0, 0.0, 'timeout')
    if world.collisions:
        result.start_collision = True
        result.collisions = set(world.collisions)
        result.end_reason = 'start_collision'
        return result
    arm, base = world.arm, world.base
    arm.set_magnet(True)
    world.step(20)
    if not arm.grasp_attached():
        result.end_reason = 'no_grasp'
        return result
    for joint in CLUTCHED_JOINTS:
        arm.set_pin_retracted(joint, True)
    world.step(int(0.15 / world.dt_s))
    dt = world.dt_s
    v = 0.0
    best = world.opening()
    stalled_s = 0.0
    limit_s = max_travel_m / speed_mps + 10.0
    t0 = world.time_s
    while world.time_s - t0 < limit_s:
        v = min(speed_mps, v + accel_mps2 * dt * 10)
        base.drive(v, 0.0)
        world.step(10)
        if not arm.grasp_attached():
            result.end_reason = 'breakaway'
            break
        best = max(best, world.opening())
        travel, _ = base.wheel_odometry()
        speed = world.data.actuator_velocity[world.model.actuator('drive').id]
        stalled_s = stalled_s + 10 * dt if (v >= speed_mps and speed < 0.2 * v) else 0.0
        if stalled_s > 1.0:
            result.end_reason = 'stall'
            break
        if travel > max_travel_m:
            result.end_reason = 'travel'
            break
    result.max_opening_attached = best
    result.travel_m = base.wheel_odometry()[0]
    result.collisions = set(world.collisions)   # while pulling; later ones are the door's swing
    base.drive(0.0, 0.0)
    arm.set_magnet(False)
    overall = best
    for _ in range(int(settle_s / (10 * dt))):
        world.step(10)
        overall = max(overall, world.opening())
    result.max_opening = overall
    result.peak_grasp_force_n = arm.peak_grasp_force_n
    return result


def reference_opening(robot: RobotGeometry, obj: ObjectProfile, theta3_rad: float,
                      gamma_rad: float, step_m: float = 0.0005,
                      max_travel_m: float = 4.0) -> tuple[float, str]:
    """Largest door angle along the straight path, and why it ends (stretched, folded, closed,
    stop). Planar chain: hinge -> wrist at r1 (door, knob and hand rigid) -> arm a -> platform."""
    if obj.kind != 'door':
        raise ValueError('reference_opening covers hinged doors only')
    d, reach, a = obj.radius_m, obj.knob_m + robot.hand_m, robot.arm_m
    r1 = math.hypot(d, reach)
    offset = math.atan2(reach, d)
    px = d - a * math.sin(theta3_rad)
    py = reach + a * math.cos(theta3_rad)
    ux, uy = -math.sin(gamma_rad), math.cos(gamma_rad)
    wx, wy = d, reach
    best, reason = 0.0, 'travel'
    t = 0.0
    while t < max_travel_m:
        t += step_m
        x, y = px + t * ux, py + t * uy
        r2 = math.hypot(x, y)
        if r2 > r1 + a or r2 < abs(r1 - a):
            reason = 'stretched' if r2 > r1 + a else 'folded'
            # exact stretch point: |p0 + t u| = r1 + a between the last two samples
            if reason == 'stretched':
                b = px * ux + py * uy
                c = px * px + py * py - (r1 + a) ** 2
                ts = -b + math.sqrt(max(0.0, b * b - c))
                best = max(best, math.atan2(py + ts * uy, px + ts * ux) - offset)
            break
        # intersection of circle(0, r1) and circle(p, a)
        along = (r2 * r2 + r1 * r1 - a * a) / (2 * r2)
        across = math.sqrt(max(0.0, r1 * r1 - along * along))
        ex, ey = x / r2, y / r2
        cands = ((along * ex - across * ey, along * ey + across * ex),
                 (along * ex + across * ey, along * ey - across * ex))
        wx, wy = min(cands, key=lambda c: (c[0] - wx) ** 2 + (c[1] - wy) ** 2)
        theta1 = math.atan2(wy, wx) - offset
        if theta1 < -1e-6:
            reason = 'closed'
            break
        if theta1 > obj.stop_angle_rad:
            best, reason = obj.stop_angle_rad, 'stop'
            break
        best = max(best, theta1)
    return best, reason
