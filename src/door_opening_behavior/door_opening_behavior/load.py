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
needs a few newtons at the handle, and the simulator's magnet peaked at 64 N. For a drawer the lever
is the cosine between the link and the slide.

`speed_limits_mps` turns a planned path into the largest speed at each point that keeps the
predicted force under a limit, with the deceleration the base needs to follow it (a backward
pass), so the drive slows ahead of a sharp bend rather than in it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atrv_common.profiles import ObjectProfile

# The fraction of the magnet's pull-off force the planned load may use. The model leaves out the
# arm's own links and joint springs and the turn-rate steps the base servo follows at once (the
# corrector's turn flips from one limit to the other): in process (bench/bench_corrected.py) the
# simulator's peak magnet force on the human door ran at 0.8-2.2 times the model's on the
# planned path at 0.5 m/s, where the load matters, and 1.5-4.6 times at 0.3 m/s, where a 10-20 N
# floor of springs dominates a small load. A third keeps a planned load at its bound under the
# rating at twice the model's error (three times on the cage, where the bound binds: it did not).
MAGNET_LOAD_FRACTION = 1.0 / 3.0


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
    def of(cls, profile: ObjectProfile) -> ObjectLoad:
        """From a doors.yaml profile: a door's leaf as a uniform plate hinged on its edge."""
        if profile.kind == 'drawer':
            return cls(profile.mass_kg, profile.damping, profile.closer_stiffness, 1.0)
        width = profile.leaf_width_m if profile.leaf_width_m is not None else profile.radius_m
        return cls(profile.mass_kg * width * width / 3.0, profile.damping,
                   profile.closer_stiffness, float(profile.radius_m))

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
    if model.kind == 'drawer':
        wx, wy = 0.0, model.knob_m + model.arm.hand_m + opening
    else:
        wx, wy = model.wrist(opening)
    dx, dy = wx - x_m, wy - y_m
    length = max(math.hypot(dx, dy), 1e-9)
    if model.kind == 'drawer':
        return abs(dy) / length
    return abs(x_m * dy - y_m * dx) / length


@dataclass(frozen=True)
class PathProfile:
    """A planned path's opening, its derivatives over the base's travel, and the magnet's
    lever (`arm_lever_m`) along it."""

    travel_m: np.ndarray
    opening: np.ndarray
    rate_per_m: np.ndarray
    bend_per_m2: np.ndarray
    lever_m: np.ndarray

    def magnet_force_n(self, load: ObjectLoad, speed_mps, accel_mps2) -> np.ndarray:
        """The magnet's force at each point (N, signed) at these speeds and accelerations."""
        return load.generalised_force(self.opening, self.rate_per_m, self.bend_per_m2,
                                      speed_mps, accel_mps2) / self.lever_m


def path_profile(travel_m, opening, lever_m, smooth_m: float = 0.05) -> PathProfile:
    """q'(s) and q''(s) of a planned (travel, opening) path, resampled evenly and smoothed over
    `smooth_m` (the base cannot follow a kink sharper than that: its turn and speed respond
    over centimetres), with the magnet's lever resampled alongside (floored at 1 mm)."""
    s = np.asarray(travel_m, dtype=float)
    q = np.asarray(opening, dtype=float)
    lever = np.maximum(np.broadcast_to(np.asarray(lever_m, dtype=float), s.shape), 1e-3)
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    s, q, lever = s[keep], q[keep], lever[keep]
    if s.size < 3:
        zeros = np.zeros(s.shape)
        return PathProfile(s, q, zeros, zeros, lever)
    step = min(0.01, smooth_m / 3.0)
    grid = np.arange(s[0], s[-1] + 0.5 * step, step)
    qg = np.interp(grid, s, q)
    width = max(1, int(round(smooth_m / step)))
    if width > 1 and grid.size > width:
        kernel = np.ones(width) / width
        # odd reflection continues the slope past either end: no bend made up there
        padded = np.pad(qg, width, mode='reflect', reflect_type='odd')
        qg = np.convolve(padded, kernel, mode='same')[width:-width]
    rate = np.gradient(qg, grid)
    bend = np.gradient(rate, grid)
    return PathProfile(grid, qg, rate, bend, np.interp(grid, s, lever))


def speed_limits_mps(load: ObjectLoad, profile: PathProfile, force_limit_n: float,
                     accel_mps2: float, top_speed_mps: float) -> np.ndarray:
    """The largest speed at each point of `profile` whose predicted magnet force stays under
    `force_limit_n` while the base accelerates or brakes at up to `accel_mps2`, no more than
    `top_speed_mps`, and low enough ahead of each point to slow to it at `accel_mps2`.

    At each point the budget is F times the magnet's lever minus the closer and the worst ramp
    term (I |q'| a); the rest bounds I |q''| v^2 + c |q'| v. Where the ramp alone takes the
    whole budget the base must move slowly enough to need no ramp there: the limit is then the
    creep the budget's tenth allows.
    """
    if not (force_limit_n > 0.0 and accel_mps2 > 0.0 and top_speed_mps > 0.0):
        raise ValueError('force limit, acceleration and top speed must be positive')
    s = profile.travel_m
    rate, bend = np.abs(profile.rate_per_m), np.abs(profile.bend_per_m2)
    full = force_limit_n * profile.lever_m
    budget = (full - abs(load.stiffness) * np.abs(profile.opening)
              - load.inertia * rate * accel_mps2)
    budget = np.maximum(budget, 0.1 * full)
    quad, lin = load.inertia * bend, abs(load.damping) * rate
    with np.errstate(divide='ignore', invalid='ignore'):
        root = np.where(quad > 1e-12,
                        (-lin + np.sqrt(lin * lin + 4.0 * quad * budget)) / (2.0 * quad),
                        np.where(lin > 1e-12, budget / lin, np.inf))
    limit = np.minimum(root, top_speed_mps)
    for k in range(limit.size - 2, -1, -1):        # slow down ahead of each limit
        ds = s[k + 1] - s[k]
        limit[k] = min(limit[k], math.sqrt(limit[k + 1] ** 2 + 2.0 * accel_mps2 * ds))
    return limit


def predicted_peak_force_n(load: ObjectLoad, profile: PathProfile, speed_mps,
                           accel_mps2: float) -> float:
    """The largest |magnet force| along `profile` driven at `speed_mps` (a number or one per
    point) with the ramp's acceleration `accel_mps2` wherever the speed changes (and none where
    it holds)."""
    v = np.broadcast_to(np.asarray(speed_mps, dtype=float), profile.travel_m.shape)
    dv = np.gradient(v * v / 2.0, profile.travel_m) if v.size > 2 else np.zeros(v.shape)
    a = np.clip(dv, -accel_mps2, accel_mps2)
    force = profile.magnet_force_n(load, v, a)
    return float(np.max(np.abs(force))) if force.size else 0.0
