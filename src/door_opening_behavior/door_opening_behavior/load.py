"""The force at the handle while the base drives the object open, and the speed that bounds it.

The magnet holds the hand to the handle plate; everything that moves the object goes through it.
A door is a leaf turning about its hinge: the torque it needs is I theta'' + c theta' + k theta
(inertia about the hinge, hinge damping, closer spring), and the handle, r from the hinge, takes
that torque as a tangential force F = torque / r. A drawer is the same in a straight line (mass,
slide damping, closer), F directly.

The base does not command the object, it commands its own path: the opening follows the path
as q(s) (the kinematics), s the base's travel. At speed v and acceleration a along the path

    q_dot = q'(s) v,    q_ddot = q''(s) v^2 + q'(s) a,

so the load has a part that grows with the square of the speed wherever q(s) bends (q'', where
the arm swings through its workspace or a turn swings the platform sideways: the path's
curvature as the object sees it), one in proportion to the platform's acceleration (q' a: the
speed ramp and the braking), the damping (q' v) and the closer (q). The leaf's inertia about
the hinge is m w^2 / 3 (a uniform plate of width w hinged on its edge).

The magnet does not push along the handle's tangent, though. With both arm joints free the arm
link is a two-force member: it pushes or pulls along its own line, from the theta4 axis to the
theta3 axis, and the door's torque is that force times the line's distance from the hinge
(`arm_lever_m`). Near the arm's reach (stretched or folded) the line passes through the hinge
and the magnet takes many times the tangential force: the human door's 30/30 grasp at 0.3 m/s
needs a few newtons at the handle, and the simulator's magnet peaked at 64 N. For a drawer the
lever is the cosine between the link and the slide.

Two parts of the load do not follow from the path. The arm's wrist and hand (a PW 70 and the
magnet, `CARRIED_MASS_KG`) ride on the handle: they add their mass at the handle's radius to the
leaf's inertia. And the base turns by ramping its turn rate at its own acceleration
(`BASE_TURN_ACCEL_RADPS2`) wherever the corrector's heading changes: the arm mount, off the
point the skid-steer turns about by r, then accelerates sideways at alpha z x r, and the part of
that along the arm link u drives the opening, q_ddot = (u . z x r) alpha / lever
(`turn_coupling_per_radps2`). It does not shrink with the speed (a flip of the turn from one
limit to the other ramps at the same acceleration at any speed) and grows as 1 / lever^2, so it
enters the bound at every point, as the closer does: the corrector may turn anywhere.

The prediction holds only while the base follows the path it was made on. `speed_limits_mps`
keeps the planned path's curvature within what the base can follow (its turn rate and turn
acceleration), and since the greedy corrector re-plans from the estimate and leaves the plan
anyway, the course model also bounds the load of the turn the base is on now, a braking distance
ahead (`ahead_profile`): where that turn swings the arm line toward the hinge the drive slows
before the lever collapses.

Since that term does not shrink with the speed, the drive also ramps its turn rate no faster
than keeps it within the bound where the base is (`turn_accel_limit_radps2`).

`speed_limits_mps` turns a path into the largest speed at each point that keeps the predicted
force under a limit, with the deceleration the base needs to follow it (a backward pass), so
the drive slows ahead of a sharp bend rather than in it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atrv_common.profiles import ObjectProfile
from door_opening_behavior.corrected import arc_platform_pose

# The fraction of the magnet's pull-off force the predicted load may use. In process
# (bench/bench_corrected.py) the simulator's peak magnet force ran at up to 2.7 times the model on
# the path the base drove (the bench steps the turn rate each tick, a step the simulated servo
# follows at its torque limit; ramped as the rFLEX does, 1.4 times) and at up to 2.1 times this
# bound: a third keeps a load at the bound under the rating at three times the model's error, and
# covers a real magnet's hold force falling with an air gap or a tilted face on the plate.
MAGNET_LOAD_FRACTION = 1.0 / 3.0

# The arm's parts that ride on the handle once the magnet holds it: the PW 70 wrist (1.8 kg) and
# the hand with the magnet (0.5 kg), the same estimates the simulator uses.
CARRIED_MASS_KG = 2.3

# The base's turn: the rFLEX ramps the turn rate toward each command at BASE_TURN_ACCEL_RADPS2
# (its default rotational acceleration, base_bridge's max_turn_accel_radps2), and the drive-away
# turns no faster than BASE_MAX_TURN_RATE_RADPS (the sequencer's course_max_turn_rate_radps,
# base_bridge's max_turn_radps).
BASE_TURN_ACCEL_RADPS2 = 2.6
BASE_MAX_TURN_RATE_RADPS = 1.0


@dataclass(frozen=True)
class ObjectLoad:
    """An object's dynamics as its handle feels them, in its opening coordinate q (rad for a
    door, m for a drawer): generalised inertia, damping and closer stiffness, and the lever
    from q to the handle (the hinge-to-handle radius; 1 for a drawer)."""

    inertia: float       # kg m^2 (door) | kg (drawer)
    damping: float       # N m s/rad | N s/m
    stiffness: float     # N m/rad | N/m
    lever_m: float

    @classmethod
    def of(cls, profile: ObjectProfile, carried_kg: float = CARRIED_MASS_KG) -> ObjectLoad:
        """From a doors.yaml profile: a door's leaf as a uniform plate hinged on its edge, plus
        the arm's `carried_kg` at the handle."""
        if profile.kind == 'drawer':
            return cls(profile.mass_kg + carried_kg, profile.damping, profile.closer_stiffness,
                       1.0)
        width = profile.leaf_width_m if profile.leaf_width_m is not None else profile.radius_m
        radius = float(profile.radius_m)
        return cls(profile.mass_kg * width * width / 3.0 + carried_kg * radius * radius,
                   profile.damping, profile.closer_stiffness, radius)

    def generalised_force(self, opening, rate_per_m, bend_per_m2, speed_mps, accel_mps2):
        """Torque about the hinge (N m; a drawer's force, N) that moves the object at
        `opening`, its opening changing by `rate_per_m` (q') and `bend_per_m2` (q'') per metre
        of the base's travel, the base at `speed_mps` and `accel_mps2` along its path (signed:
        + opens). Numbers or numpy arrays (elementwise)."""
        q_dot = rate_per_m * speed_mps
        q_ddot = bend_per_m2 * speed_mps * speed_mps + rate_per_m * accel_mps2
        return self.inertia * q_ddot + self.damping * q_dot + self.stiffness * opening

    def handle_force_n(self, opening, rate_per_m, bend_per_m2, speed_mps, accel_mps2):
        """That torque as a force along the handle's tangent (N)."""
        return self.generalised_force(opening, rate_per_m, bend_per_m2, speed_mps,
                                      accel_mps2) / self.lever_m


def arm_lever_m(model, x_m: float, y_m: float, opening: float) -> float:
    """The magnet's lever on the object with the platform point at (x, y) (door frame) and the
    object at `opening`: for a door the distance of the arm link's line (theta4 axis to theta3
    axis) from the hinge, in m; for a drawer the cosine between that line and the slide. The
    magnet's force is the generalised force over it."""
    dx, dy, length = _arm_line(model, x_m, y_m, opening)
    if model.kind == 'drawer':
        return abs(dy) / length
    return abs(x_m * dy - y_m * dx) / length


def _arm_line(model, x_m: float, y_m: float, opening: float) -> tuple[float, float, float]:
    """The arm link's line from the platform point (x, y) to the wrist with the object at
    `opening`: (dx, dy, its length), door frame."""
    if model.kind == 'drawer':
        wx, wy = 0.0, model.knob_m + model.arm.hand_m + opening
    else:
        wx, wy = model.wrist(opening)
    dx, dy = wx - x_m, wy - y_m
    return dx, dy, max(math.hypot(dx, dy), 1e-9)


def turn_coupling_per_radps2(model, mount_m: tuple[float, float], x_m: float, y_m: float,
                             phi_rad: float, opening: float) -> float:
    """How fast the opening accelerates per unit of the base's yaw acceleration (rad, or m for a
    drawer, per rad/s^2) with the platform point (the arm mount) at (x, y) and the platform
    heading `phi_rad` (from +Y, as the kinematics has it): the mount, `mount_m` (x, y) off the
    base's centre, moves sideways by its offset times the yaw acceleration, and only the part
    of that along the arm link moves the handle (over the magnet's lever, `arm_lever_m`)."""
    dx, dy, length = _arm_line(model, x_m, y_m, opening)
    yaw = phi_rad + math.pi / 2.0
    c, s = math.cos(yaw), math.sin(yaw)
    rx, ry = c * mount_m[0] - s * mount_m[1], s * mount_m[0] + c * mount_m[1]
    along = abs(-ry * dx + rx * dy) / length             # (z x r) . u
    return along / max(arm_lever_m(model, x_m, y_m, opening), 1e-3)


@dataclass(frozen=True)
class PathProfile:
    """A planned path's opening, its derivatives over the base's travel, the magnet's lever
    (`arm_lever_m`), the opening's response to the base's yaw acceleration
    (`turn_coupling_per_radps2`) and the path's curvature along it."""

    travel_m: np.ndarray
    opening: np.ndarray
    rate_per_m: np.ndarray
    bend_per_m2: np.ndarray
    lever_m: np.ndarray
    turn_per_radps2: np.ndarray | float = 0.0
    curvature_per_m: np.ndarray | float = 0.0        # the heading's turn per metre of travel

    def turn_force_n(self, load: ObjectLoad, turn_accel_radps2: float) -> np.ndarray:
        """The magnet's force of a turn ramping at `turn_accel_radps2` at each point (N, >= 0)."""
        return load.inertia * np.abs(self.turn_per_radps2) * turn_accel_radps2 / self.lever_m

    def magnet_force_n(self, load: ObjectLoad, speed_mps, accel_mps2,
                       turn_accel_radps2: float = 0.0) -> np.ndarray:
        """The magnet's force at each point (N, signed) at these speeds and accelerations,
        a turn ramping at `turn_accel_radps2` adding to its size."""
        force = load.generalised_force(self.opening, self.rate_per_m, self.bend_per_m2,
                                       speed_mps, accel_mps2) / self.lever_m
        return force + np.where(force < 0.0, -1.0, 1.0) * self.turn_force_n(
            load, turn_accel_radps2)


def _smoothed(grid: np.ndarray, s: np.ndarray, values: np.ndarray,
              smooth_m: float) -> np.ndarray:
    """`values` over `s` resampled on `grid` and averaged over `smooth_m`."""
    out = np.interp(grid, s, values)
    step = grid[1] - grid[0]
    width = max(1, int(round(smooth_m / step)))
    if width > 1 and grid.size > width:
        kernel = np.ones(width) / width
        # odd reflection continues the slope past either end: no bend made up there
        padded = np.pad(out, width, mode='reflect', reflect_type='odd')
        out = np.convolve(padded, kernel, mode='same')[width:-width]
    return out


def path_profile(travel_m, opening, lever_m, smooth_m: float = 0.05,
                 turn_per_radps2=0.0, heading_rad=None) -> PathProfile:
    """q'(s) and q''(s) of a planned (travel, opening) path, resampled evenly and smoothed over
    `smooth_m` (the base cannot follow a kink sharper than that: its turn and speed respond
    over centimetres), with the magnet's lever (floored at 1 mm) and the turn coupling
    resampled alongside, and the curvature of `heading_rad` (if given) smoothed alike."""
    s = np.asarray(travel_m, dtype=float)
    q = np.asarray(opening, dtype=float)
    lever = np.maximum(np.broadcast_to(np.asarray(lever_m, dtype=float), s.shape), 1e-3)
    turn = np.broadcast_to(np.asarray(turn_per_radps2, dtype=float), s.shape)
    heading = (np.zeros(s.shape) if heading_rad is None
               else np.unwrap(np.asarray(heading_rad, dtype=float)))
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    s, q, lever, turn, heading = s[keep], q[keep], lever[keep], turn[keep], heading[keep]
    if s.size < 3:
        zeros = np.zeros(s.shape)
        return PathProfile(s, q, zeros, zeros, lever, turn, zeros)
    step = min(0.01, smooth_m / 3.0)
    grid = np.arange(s[0], s[-1] + 0.5 * step, step)
    qg = _smoothed(grid, s, q, smooth_m)
    rate = np.gradient(qg, grid)
    bend = np.gradient(rate, grid)
    curvature = np.gradient(_smoothed(grid, s, heading, smooth_m), grid)
    return PathProfile(grid, qg, rate, bend, np.interp(grid, s, lever), np.interp(grid, s, turn),
                       curvature)


def corrected_path_profile(model, robot, path: np.ndarray) -> PathProfile:
    """The `path_profile` of a corrected drive's path (corrected.py's rows: travel, x, y, phi,
    opening, ...), with the magnet's lever and the turn coupling of the robot's arm mount."""
    mount = (robot.mount_x_m, robot.mount_y_m)
    rows = np.asarray(path, dtype=float)
    return path_profile(
        rows[:, 0], rows[:, 4], [arm_lever_m(model, x, y, q) for x, y, q in rows[:, (1, 2, 4)]],
        turn_per_radps2=[turn_coupling_per_radps2(model, mount, x, y, phi, q)
                         for x, y, phi, q in rows[:, 1:5]], heading_rad=rows[:, 3])


def speed_limits_mps(load: ObjectLoad, profile: PathProfile, force_limit_n: float,
                     accel_mps2: float, top_speed_mps: float,
                     turn_accel_radps2: float = BASE_TURN_ACCEL_RADPS2,
                     max_turn_rate_radps: float = BASE_MAX_TURN_RATE_RADPS) -> np.ndarray:
    """The largest speed at each point of `profile` whose predicted magnet force stays under
    `force_limit_n` while the base accelerates or brakes at up to `accel_mps2` and turns at
    `turn_accel_radps2`, at which the base can follow the path's curvature (its turn rate
    kappa v within `max_turn_rate_radps`, the turn rate's change kappa' v^2 within
    `turn_accel_radps2`: else the base falls off the planned path onto one the prediction
    does not know), no more than `top_speed_mps`, and low enough ahead of each point to slow
    to it at `accel_mps2`.

    At each point the budget is F times the magnet's lever minus the closer, the turn's term
    and the worst ramp term (I |q'| a); the rest bounds I |q''| v^2 + c |q'| v. Where these
    take the whole budget the base must move slowly enough to need no ramp there: the limit is
    then the creep the budget's tenth allows.
    """
    if not (force_limit_n > 0.0 and accel_mps2 > 0.0 and top_speed_mps > 0.0):
        raise ValueError('force limit, acceleration and top speed must be positive')
    s = profile.travel_m
    rate, bend = np.abs(profile.rate_per_m), np.abs(profile.bend_per_m2)
    full = force_limit_n * profile.lever_m
    budget = (full - abs(load.stiffness) * np.abs(profile.opening)
              - load.inertia * rate * accel_mps2
              - profile.turn_force_n(load, turn_accel_radps2) * profile.lever_m)
    budget = np.maximum(budget, 0.1 * full)
    quad, lin = load.inertia * bend, abs(load.damping) * rate
    with np.errstate(divide='ignore', invalid='ignore'):
        root = np.where(quad > 1e-12,
                        (-lin + np.sqrt(lin * lin + 4.0 * quad * budget)) / (2.0 * quad),
                        np.where(lin > 1e-12, budget / lin, np.inf))
    kappa = np.broadcast_to(np.asarray(profile.curvature_per_m, dtype=float), s.shape)
    turn_change = np.abs(np.gradient(kappa, s)) if s.size > 2 else np.zeros(s.shape)
    with np.errstate(divide='ignore', invalid='ignore'):
        follow = np.minimum(np.where(kappa != 0.0, max_turn_rate_radps / np.abs(kappa), np.inf),
                            np.where(turn_change > 1e-9,
                                     np.sqrt(turn_accel_radps2 / turn_change), np.inf))
    limit = np.minimum(np.minimum(root, follow), top_speed_mps)
    for k in range(limit.size - 2, -1, -1):        # slow down ahead of each limit
        ds = s[k + 1] - s[k]
        limit[k] = min(limit[k], math.sqrt(limit[k + 1] ** 2 + 2.0 * accel_mps2 * ds))
    return limit


def ahead_profile(model, robot, x_m: float, y_m: float, phi_rad: float, curvature_per_m: float,
                  opening: float, theta3_rad: float, length_m: float = 0.5,
                  step_m: float = 0.01) -> PathProfile | None:
    """The `path_profile` of driving on from the platform point (x, y), heading `phi_rad`, with
    the base turning at `curvature_per_m` about its own centre (the mount swinging with it), the
    object at `opening` and the wrist at `theta3_rad`: the load of the path the base is on now,
    whatever the plan said (None where the chain has no solution at once)."""
    mount = (robot.mount_x_m, robot.mount_y_m)
    travel, openings, levers, turns, headings = [], [], [], [], []
    near = (opening, theta3_rad)
    for s in np.arange(0.0, length_m + 0.5 * step_m, step_m):
        px, py, phi = arc_platform_pose(x_m, y_m, phi_rad, curvature_per_m, float(s), mount)
        sol = model.inverse(px, py, phi, near=near)
        if sol is None:
            break
        near = (sol[0], sol[1])
        travel.append(s)
        openings.append(sol[0])
        levers.append(arm_lever_m(model, px, py, sol[0]))
        turns.append(turn_coupling_per_radps2(model, mount, px, py, phi, sol[0]))
        headings.append(phi)
    if len(travel) < 3:
        return None
    return path_profile(travel, openings, levers, turn_per_radps2=turns, heading_rad=headings)


def turn_accel_limit_radps2(load: ObjectLoad, turn_per_radps2: float, lever_m: float,
                            force_limit_n: float, floor_radps2: float = 0.5,
                            ceiling_radps2: float = BASE_TURN_ACCEL_RADPS2) -> float:
    """The fastest the base may ramp its turn rate where the opening answers its yaw
    acceleration by `turn_per_radps2` (`turn_coupling_per_radps2`) through the magnet's lever
    `lever_m`: the turn's own share of the magnet's force (`PathProfile.turn_force_n`) at most
    `force_limit_n`, within [floor, ceiling] (the base must still answer a turn it is told
    to end; the rFLEX's own ramp caps it)."""
    share = load.inertia * abs(turn_per_radps2) / max(lever_m, 1e-3)     # N per rad/s^2
    if share <= 1e-12:
        return ceiling_radps2
    return min(ceiling_radps2, max(floor_radps2, force_limit_n / share))


def follow_speed_mps(curvature_per_m: float,
                     max_turn_rate_radps: float = BASE_MAX_TURN_RATE_RADPS) -> float:
    """The fastest the base follows a turn of `curvature_per_m` (its turn rate capped)."""
    return max_turn_rate_radps / abs(curvature_per_m) if curvature_per_m else math.inf


def predicted_peak_force_n(load: ObjectLoad, profile: PathProfile, speed_mps,
                           accel_mps2: float,
                           turn_accel_radps2: float = BASE_TURN_ACCEL_RADPS2) -> float:
    """The largest |magnet force| along `profile` driven at `speed_mps` (a number or one per
    point) with the ramp's acceleration `accel_mps2` wherever the speed changes (and none where
    it holds), a turn ramping at `turn_accel_radps2` anywhere."""
    v = np.broadcast_to(np.asarray(speed_mps, dtype=float), profile.travel_m.shape)
    dv = np.gradient(v * v / 2.0, profile.travel_m) if v.size > 2 else np.zeros(v.shape)
    a = np.clip(dv, -accel_mps2, accel_mps2)
    force = profile.magnet_force_n(load, v, a, turn_accel_radps2)
    return float(np.max(np.abs(force))) if force.size else 0.0
