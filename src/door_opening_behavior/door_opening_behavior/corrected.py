"""Course-corrected drive-away: a curved platform path re-planned from the door-angle estimate.

The paper drives straight and notes that real-time course adjustment would keep the required
pose inside the arm's workspace (its Section IV.A and future work). Here the path is re-planned
every `replan_step_m` of travel (at 0.5 m/s and 2 cm that is 25 Hz) from the current estimate of
the door angle and wrist angle: every heading reachable within the curvature limit is scored by
the closed-form straight-drive prediction from the current state, and the base turns to the best
one. "Best": among headings that are predicted to reach the target opening, the one that gets
there soonest; if none does, the one predicted to open furthest. Holding the current heading is
always a candidate, so the predicted result never gets worse than driving straight on.

The platform is modelled as a unicycle at the theta4 axis (heading = phi, the base's drive
direction), or, with `mount_m`, as a base turning about a point the theta4 axis sits off (a
turn then also swings the platform point sideways). ROS-free. `corrected_drive` predicts the
whole corrected drive (`door_trials plan --corrected`, `door_trials correct`, the sweep's model
columns); the door_opener, with `course_correction` on, asks `CourseCorrector` on every tick
from its odometry estimate (`door_estimator.plan_trial`'s course model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from door_opening_behavior.kinematics import (
    LIMITS,
    DoorModel,
    DrawerModel,
    Prediction,
)
from door_opening_behavior.planner import PAPER_ANGLES_RAD

LIMIT_TARGET = 'target_reached'   # the corrected drive reached its target opening
_SHUT_TOLERANCE = 1e-9            # an opening this far below shut is still shut (rounding)


@dataclass(frozen=True)
class Heading:
    """One re-planning decision."""

    heading_rad: float
    predicted_max: float        # predicted opening if driven straight from here at heading
    travel_to_target_m: float   # nan if that heading is predicted not to reach the target
    travel_m: float             # where that straight prediction ends
    limit: str


class CourseCorrector:
    """Chooses the next platform heading from the current (opening, theta3, heading) estimate."""

    def __init__(self, model: DoorModel | DrawerModel, target: float | None = None,
                 replan_step_m: float = 0.02, max_curvature_per_m: float = 2.0,
                 headings: int = 41, mount_m: tuple[float, float] = (0.0, 0.0)) -> None:
        """`mount_m`: the theta4 axis in the base's own frame (x forward, y left) relative to
        the point the base turns about. (0, 0) is the paper's unicycle at the platform point;
        otherwise a turn also swings the platform point sideways, and every candidate heading
        is judged from where that swing leaves it."""
        if not (replan_step_m > 0 and max_curvature_per_m >= 0 and headings >= 1):
            raise ValueError('replan_step_m > 0, max_curvature_per_m >= 0, headings >= 1')
        self.model = model
        self.mount_m = (float(mount_m[0]), float(mount_m[1]))
        self.target = model.success_rad if target is None else float(target)
        self.replan_step_m = float(replan_step_m)
        self.max_turn_rad = max_curvature_per_m * replan_step_m
        count = headings | 1          # odd, so that 0 (hold the heading) is a candidate
        self._offsets = np.linspace(-self.max_turn_rad, self.max_turn_rad, count)

    def choose(self, opening: float, theta3: float, heading: float) -> Heading:
        """The heading to drive next (curvature-limited), with its straight prediction."""
        headings = heading + self._offsets
        openings, theta3s = self._swung_states(opening, theta3, heading)
        bad = ~np.isfinite(openings)             # the swing alone leaves the workspace
        openings[bad], theta3s[bad] = opening, theta3
        pred = self.model.straight_from(openings, theta3s, headings)
        to_target = self._travel_to_target(pred, openings, theta3s, headings)
        pred.max_opening[bad] = -np.inf
        to_target[bad] = np.nan
        reach = np.isfinite(to_target)
        if reach.any():
            k = int(np.argmin(np.where(reach, to_target, np.inf)))
        else:
            # Largest predicted opening; ties (e.g. all at a stop) by the longest remaining run.
            best = pred.max_opening.max()
            ties = np.where(pred.max_opening >= best - 1e-12, -pred.travel_m, np.inf)
            k = int(np.argmin(ties))
        return Heading(float(headings[k]), float(pred.max_opening[k]), float(to_target[k]),
                       float(pred.travel_m[k]), LIMITS[int(pred.limit_index[k])])

    def _swung_states(self, opening: float, theta3: float,
                      heading: float) -> tuple[np.ndarray, np.ndarray]:
        """(opening, theta3) per candidate once the base has turned onto it (NaN: lost, or the
        swing would push the object past shut: the kinematics solve that, but a door against
        its frame or a drawer in its carcass cannot follow, and the grasp takes the force)."""
        n = self._offsets.shape
        if self.mount_m == (0.0, 0.0):
            return np.full(n, float(opening)), np.full(n, float(theta3))
        x, y = _platform_xy(self.model, opening, theta3, heading)
        openings, theta3s = np.full(n, np.nan), np.full(n, np.nan)
        for k, delta in enumerate(self._offsets):
            sx, sy = _swing(heading, float(delta), self.mount_m)
            sol = self.model.inverse(x + sx, y + sy, heading + float(delta),
                                     near=(opening, theta3))
            if sol is not None and sol[0] >= -_SHUT_TOLERANCE:
                openings[k], theta3s[k] = sol[0], sol[1]
        return openings, theta3s

    def _travel_to_target(self, pred, openings, theta3s, headings) -> np.ndarray:
        out = np.full(headings.shape, np.nan)
        if abs(self.target - self.model.success_rad) < 1e-12:
            out = np.where(pred.success, pred.success_travel_m, np.nan)
        else:
            for k in np.flatnonzero(pred.max_opening >= self.target):
                out[k] = _travel_from_state(self.model, float(openings[k]), float(theta3s[k]),
                                            headings[k], self.target, float(pred.travel_m[k]))
        return np.where(openings >= self.target, 0.0, out)


def _platform_xy(model, opening: float, theta3: float, heading: float) -> tuple[float, float]:
    theta4 = heading - opening - theta3 if model.kind == 'door' else heading - theta3
    x, y, _ = model.forward(opening, theta3, theta4)
    return x, y


def _swing(heading: float, delta: float, mount_m: tuple[float, float]) -> tuple[float, float]:
    """Door-frame shift of the platform point when the base turns by `delta` about its own
    turning point, the point sitting at `mount_m` in the base frame (x forward, y left)."""
    mx, my = mount_m
    a = mx * (math.cos(delta) - 1.0) - my * math.sin(delta)     # base frame, before the turn
    b = mx * math.sin(delta) + my * (math.cos(delta) - 1.0)
    # base x (forward) is (-sin h, cos h) in the door frame, base y (left) is (-cos h, -sin h)
    return (-a * math.sin(heading) - b * math.cos(heading),
            a * math.cos(heading) - b * math.sin(heading))


def _travel_from_state(model, opening: float, theta3: float, heading: float, target: float,
                       end_m: float) -> float:
    """Bisection for the travel to `target` on a straight from a mid-drive state (monotone)."""
    x0, y0 = _platform_xy(model, opening, theta3, heading)
    lo, hi = 0.0, end_m
    near = (opening, theta3)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        sol = model.inverse(x0 - mid * math.sin(heading), y0 + mid * math.cos(heading),
                            heading, near=near)
        if sol is not None and sol[0] < target:
            lo = mid
        else:
            hi = mid
    return hi


@dataclass(frozen=True)
class CorrectedResult:
    """Predicted outcome of the course-corrected drive.

    path rows: travel_m, x_m, y_m, phi_rad (platform heading), opening, theta3_rad.
    """

    theta3_0_rad: float
    gamma_rad: float
    success: bool
    max_opening: float
    travel_m: float
    limit: str
    target: float
    path: np.ndarray


def corrected_drive(model: DoorModel | DrawerModel, theta3_0: float, gamma: float,
                    target: float | None = None, replan_step_m: float = 0.02,
                    max_curvature_per_m: float = 2.0, headings: int = 41,
                    max_travel_m: float = 8.0,
                    mount_m: tuple[float, float] = (0.0, 0.0)) -> CorrectedResult:
    """Simulate the re-planned drive from the grasp at (theta3_0, gamma) to the target opening
    (each step: turn onto the chosen heading, swinging the platform point by `mount_m`, then
    drive straight)."""
    corrector = CourseCorrector(model, target, replan_step_m, max_curvature_per_m, headings,
                                mount_m)
    target = corrector.target
    opening, theta3, heading = 0.0, float(theta3_0), float(gamma)
    x, y, _ = model.start_pose(theta3_0, gamma)
    travel = 0.0
    rows = [(0.0, x, y, heading, opening, theta3)]
    limit = LIMITS[0]
    best_seen = 0.0
    while travel < max_travel_m:
        if opening >= target - 1e-12:
            limit = LIMIT_TARGET
            break
        choice = corrector.choose(opening, theta3, heading)
        if choice.predicted_max <= opening + 1e-9:
            limit = choice.limit
            break
        if np.isfinite(choice.travel_to_target_m) and \
                choice.travel_to_target_m <= replan_step_m:
            step, final = choice.travel_to_target_m, True
        elif choice.travel_m <= replan_step_m:
            # The straight prediction ends within this step: stop at its end, with its reason.
            step, final = choice.travel_m, True
        else:
            step, final = replan_step_m, False
        sx, sy = _swing(heading, choice.heading_rad - heading, corrector.mount_m)
        heading = choice.heading_rad
        nx, ny = x + sx - step * math.sin(heading), y + sy + step * math.cos(heading)
        sol = model.inverse(nx, ny, heading, near=(opening, theta3))
        if sol is None:       # numerically on the boundary: keep the last valid state
            limit = choice.limit
            break
        x, y, travel = nx, ny, travel + step
        opening, theta3 = sol[0], sol[1]
        best_seen = max(best_seen, opening)
        rows.append((travel, x, y, heading, opening, theta3))
        if final:
            limit = LIMIT_TARGET if opening >= target - 1e-9 else choice.limit
            if limit == LIMIT_TARGET:
                opening = max(opening, target)
            break
    best_seen = max(best_seen, opening)
    success = best_seen >= target - 1e-9
    return CorrectedResult(float(theta3_0), float(gamma), bool(success), float(best_seen),
                           float(travel), limit if not success else LIMIT_TARGET, target,
                           np.array(rows))


@dataclass(frozen=True)
class Comparison:
    theta3_0_rad: float
    gamma_rad: float
    straight: Prediction
    corrected: CorrectedResult


def compare_paper_poses(model: DoorModel | DrawerModel, **kwargs) -> list[Comparison]:
    """Straight vs corrected from the paper's 16 start poses (theta3, gamma in 0/30/60/90 deg)."""
    rows = []
    for t3 in PAPER_ANGLES_RAD:
        for g in PAPER_ANGLES_RAD:
            rows.append(Comparison(t3, g, model.predict_straight(t3, g),
                                   corrected_drive(model, t3, g, **kwargs)))
    return rows
