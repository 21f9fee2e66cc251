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
# arm's own links, the base's lag and turn transients and the contact solver's spikes: in the
# simulator the peak magnet force ran at two to three times the door's inertial load alone (the
# course-corrected sweeps in docs/sweep-human-corrected.md), so the planned load stays at a
# third of the rating.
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

    def handle_force_n(self, opening, rate_per_m, bend_per_m2, speed_mps, accel_mps2):
        """Force at the handle (N, signed: + pulls the object open) with the object at
        `opening`, its opening changing by `rate_per_m` (q') and `bend_per_m2` (q'') per metre
        of the base's travel, the base at `speed_mps` and `accel_mps2` along its path. Numbers
        or numpy arrays (elementwise)."""
        q_dot = rate_per_m * speed_mps
        q_ddot = bend_per_m2 * speed_mps * speed_mps + rate_per_m * accel_mps2
        return (self.inertia * q_ddot + self.damping * q_dot
                + self.stiffness * opening) / self.lever_m


@dataclass(frozen=True)
class PathProfile:
    """A planned path's opening and its derivatives over the base's travel."""

    travel_m: np.ndarray
    opening: np.ndarray
    rate_per_m: np.ndarray
    bend_per_m2: np.ndarray


def path_profile(travel_m, opening, smooth_m: float = 0.05) -> PathProfile:
    """q'(s) and q''(s) of a planned (travel, opening) path, resampled evenly and smoothed over
    `smooth_m` (the base cannot follow a kink sharper than that: its turn and speed respond
    over centimetres)."""
    s = np.asarray(travel_m, dtype=float)
    q = np.asarray(opening, dtype=float)
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    s, q = s[keep], q[keep]
    if s.size < 3:
        zeros = np.zeros(s.shape)
        return PathProfile(s, q, zeros, zeros)
    step = min(0.01, smooth_m / 3.0)
    grid = np.arange(s[0], s[-1] + 0.5 * step, step)
    qg = np.interp(grid, s, q)
    width = max(1, int(round(smooth_m / step)))
    if width > 1 and grid.size > width:
        kernel = np.ones(width) / width
        padded = np.concatenate([np.full(width, qg[0]), qg, np.full(width, qg[-1])])
        qg = np.convolve(padded, kernel, mode='same')[width:-width]
    rate = np.gradient(qg, grid)
    bend = np.gradient(rate, grid)
    return PathProfile(grid, qg, rate, bend)


def speed_limits_mps(load: ObjectLoad, profile: PathProfile, force_limit_n: float,
                     accel_mps2: float, top_speed_mps: float) -> np.ndarray:
    """The largest speed at each point of `profile` whose predicted handle force stays under
    `force_limit_n` while the base accelerates or brakes at up to `accel_mps2`, no more than
    `top_speed_mps`, and low enough ahead of each point to slow to it at `accel_mps2`.

    At each point the budget is F r minus the closer and the worst ramp term (I |q'| a); the
    rest bounds I |q''| v^2 + c |q'| v. Where the ramp alone takes the whole budget the base
    must move slowly enough to need no ramp there: the limit is then the creep the budget's
    tenth allows.
    """
    if not (force_limit_n > 0.0 and accel_mps2 > 0.0 and top_speed_mps > 0.0):
        raise ValueError('force limit, acceleration and top speed must be positive')
    s = profile.travel_m
    rate, bend = np.abs(profile.rate_per_m), np.abs(profile.bend_per_m2)
    budget = (force_limit_n * load.lever_m - abs(load.stiffness) * np.abs(profile.opening)
              - load.inertia * rate * accel_mps2)
    budget = np.maximum(budget, 0.1 * force_limit_n * load.lever_m)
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
    """The largest |force| along `profile` driven at `speed_mps` (a number or one per point)
    with the ramp's acceleration `accel_mps2` wherever the speed changes (and none where it
    holds)."""
    v = np.broadcast_to(np.asarray(speed_mps, dtype=float), profile.travel_m.shape)
    dv = np.gradient(v * v / 2.0, profile.travel_m) if v.size > 2 else np.zeros(v.shape)
    a = np.clip(dv, -accel_mps2, accel_mps2)
    force = load.handle_force_n(profile.opening, profile.rate_per_m, profile.bend_per_m2, v, a)
    return float(np.max(np.abs(force))) if force.size else 0.0
