"""Course-corrected drive-away: a curved platform path re-planned from the door-angle estimate.

The paper drives straight and notes that real-time course adjustment would keep the required
pose inside the arm's workspace (its Section IV.A and future work). Here the path is re-planned
every `replan_step_m` of travel (at 0.5 m/s and 2 cm that is 25 Hz) from the current estimate of
the door angle and wrist angle: every heading reachable within the curvature limit is scored by
the closed-form straight-drive prediction from the current state, and the base turns to the best
one. "Best": among headings that are predicted to reach the target opening, the one that gets
there soonest; if none does, the one predicted to open furthest. Holding the current heading is
always a candidate, so the predicted result never gets worse than driving straight on.

Guards keep the drive where the real base can follow it. `room_m` and `reach_margin_m`: a
heading is a candidate only while its straight prediction leaves `room_m` of travel before the
platform point comes within `reach_margin_m` of the arm's workspace edge, so the base can still
brake (and the odometry's lag is covered) wherever the re-planning leads; without them the best
heading runs along the arm's reach and a real base, a tick late, stretches the arm and tears
the grasp off (already inside the margin, only headings that lead out of it are candidates;
where each of those closes the object on a straight, because the turn's swing pulls it back,
one that climbs out steeply is still taken: a real base a tick late on its turn ends there, and
the curve beyond opens the object again).
`free_space` (`FreeSpace`): the base footprint, one step and up to `lookahead_m` ahead along
the arc of the candidate's curvature (the base keeps turning on it until the next choice, and
while it brakes) and `lookahead_m` along the straight heading, keeps its margin in front of the
wall plane and from the door leaf at the opening predicted there (a heading may come no
closer than the base already is, where a start pose sits inside the margin). With no
candidate left the corrector answers `LIMIT_NO_HEADING`: the drive brakes.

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
    LIMIT_CLOSING,
    LIMITS,
    DoorModel,
    DrawerModel,
    Prediction,
    RobotProfile,
)
from door_opening_behavior.planner import PAPER_ANGLES_RAD, segment_box_distance_m

LIMIT_TARGET = 'target_reached'   # the corrected drive reached its target opening
# no heading keeps the braking room and the base's clearance from the wall and the leaf
LIMIT_NO_HEADING = 'no_free_heading'
_SHUT_TOLERANCE = 1e-9            # an opening this far below shut is still shut (rounding)
# Inside the reach margin with no way out that opens the object on a straight, a heading that
# closes it may still lead on if the platform point gains this much margin per metre of travel.
RECOVERY_CLIMB = 0.25


@dataclass(frozen=True)
class FreeSpace:
    """What the corrected drive keeps the base footprint clear of, and by how much: the wall
    plane y = 0 (the shut door lies in it) and, for a door, its leaf from the hinge to the free
    edge at the opening."""

    robot: RobotProfile
    wall_m: float = 0.05
    leaf_width_m: float | None = None     # None: no leaf to keep clear of (a drawer)
    leaf_m: float = 0.05
    lookahead_m: float = 0.3

    def distances_m(self, x_m: float, y_m: float, phi_rad: float,
                    opening: float) -> tuple[float, float]:
        """(wall, leaf): how far the footprint at platform pose (x, y, phi) is from the wall
        plane and, with a leaf at `opening` rad, from the leaf (0 where it crosses the
        footprint; inf without a leaf)."""
        corners = self.robot.footprint(x_m, y_m, phi_rad)
        wall = float(np.min(corners[..., 1]))
        if self.leaf_width_m is None:
            return wall, math.inf
        bx, by, yaw = self.robot.base_pose(x_m, y_m, phi_rad)
        c, s = math.cos(yaw), math.sin(yaw)
        half = (self.robot.footprint_length_m / 2, self.robot.footprint_width_m / 2)
        tip = (self.leaf_width_m * math.cos(opening), self.leaf_width_m * math.sin(opening))
        ends = [(c * (px - bx) + s * (py - by), -s * (px - bx) + c * (py - by))
                for px, py in ((0.0, 0.0), tip)]
        return wall, segment_box_distance_m(ends[0], ends[1], *half)

    def clearance_m(self, x_m: float, y_m: float, phi_rad: float, opening: float) -> float:
        """How far the footprint stays outside its margins: the smaller of (wall distance -
        wall_m) and (leaf distance - leaf_m); < 0: too close."""
        wall, leaf = self.distances_m(x_m, y_m, phi_rad, opening)
        return min(wall - self.wall_m, leaf - self.leaf_m)


@dataclass(frozen=True)
class Heading:
    """One re-planning decision."""

    heading_rad: float
    predicted_max: float        # predicted opening if driven straight from here at heading
    travel_to_target_m: float   # nan if that heading is predicted not to reach the target
    travel_m: float             # where that straight prediction ends
    limit: str
    room_m: float = math.inf    # travel left on that straight before the corrector's room_m
    # inside the reach margin on a heading that climbs out while closing the object a little
    recovering: bool = False


class CourseCorrector:
    """Chooses the next platform heading from the current (opening, theta3, heading) estimate."""

    def __init__(self, model: DoorModel | DrawerModel, target: float | None = None,
                 replan_step_m: float = 0.02, max_curvature_per_m: float = 2.0,
                 headings: int = 41, mount_m: tuple[float, float] = (0.0, 0.0),
                 room_m: float = 0.0, free_space: FreeSpace | None = None,
                 reach_margin_m: float = 0.0) -> None:
        """`mount_m`: the theta4 axis in the base's own frame (x forward, y left) relative to
        the point the base turns about. (0, 0) is the paper's unicycle at the platform point;
        otherwise a turn also swings the platform point sideways, and every candidate heading
        is judged from where that swing leaves it. `room_m`, `free_space`, `reach_margin_m`:
        the guards (module docstring); 0 and None: none."""
        if not (replan_step_m > 0 and max_curvature_per_m >= 0 and headings >= 1
                and room_m >= 0 and reach_margin_m >= 0):
            raise ValueError('replan_step_m > 0, max_curvature_per_m >= 0, headings >= 1, '
                             'room_m >= 0, reach_margin_m >= 0')
        self.model = model
        self.room_m = float(room_m)
        self.reach_margin_m = float(reach_margin_m)
        self.free_space = free_space
        self.mount_m = (float(mount_m[0]), float(mount_m[1]))
        self.target = model.success_rad if target is None else float(target)
        self.replan_step_m = float(replan_step_m)
        self.max_turn_rad = max_curvature_per_m * replan_step_m
        count = headings | 1          # odd, so that 0 (hold the heading) is a candidate
        self._offsets = np.linspace(-self.max_turn_rad, self.max_turn_rad, count)

    def choose(self, opening: float, theta3: float, heading: float) -> Heading:
        """The heading to drive next (curvature-limited), with its straight prediction."""
        headings = heading + self._offsets
        recovering = False
        openings, theta3s = self._swung_states(opening, theta3, heading)
        bad = ~np.isfinite(openings)             # the swing alone leaves the workspace
        openings[bad], theta3s[bad] = opening, theta3
        pred = self.model.straight_from(openings, theta3s, headings)
        to_target = self._travel_to_target(pred, openings, theta3s, headings)
        pred.max_opening[bad] = -np.inf
        to_target[bad] = np.nan
        room = pred.travel_m.copy()
        if self.reach_margin_m > 0.0:
            room = np.minimum(room, self._reach_room(openings, theta3s, headings))
        allowed = ~bad & (room >= self.room_m)
        if self.reach_margin_m > 0.0 and not allowed.any():
            # already inside the reach margin: the headings that lead out of it again
            x, y = _platform_xy(self.model, opening, theta3, heading)
            now = self.model.workspace_margin_m(x, y)
            ahead = np.array([self._margin_ahead(openings[k], theta3s[k], headings[k])
                              for k in range(len(headings))])
            allowed = ~bad & (ahead > now + 1e-6) & (pred.travel_m >= self.room_m)
            # their room: to the workspace's very edge, so the speed planned from it slows
            edge = self._reach_room(openings, theta3s, headings, 0.0)
            room = np.where(allowed, np.minimum(pred.travel_m, edge), room)
            if not allowed.any():
                # every way out closes the object on a straight (the turn's swing pulls it
                # back): climbing out steeply enough anyway is still a way on, the curve after
                # it opens again where no straight does
                closing = pred.limit_index == LIMITS.index(LIMIT_CLOSING)
                allowed = ~bad & closing & (ahead >= now + RECOVERY_CLIMB * self.replan_step_m)
                room = np.where(allowed, edge, room)
                recovering = bool(allowed.any())
        if self.free_space is not None:
            allowed &= self._free(opening, theta3, heading, headings, openings, theta3s,
                                  pred.travel_m, allowed)
        if not allowed.any():
            return Heading(float(heading), opening, math.nan, 0.0, LIMIT_NO_HEADING, 0.0)
        pred.max_opening[~allowed] = -np.inf
        to_target[~allowed] = np.nan
        reach = np.isfinite(to_target)
        if reach.any():
            k = int(np.argmin(np.where(reach, to_target, np.inf)))
        else:
            # Largest predicted opening; ties (e.g. all at a stop) by the longest remaining run.
            best = pred.max_opening.max()
            ties = np.where(pred.max_opening >= best - 1e-12, -pred.travel_m, np.inf)
            k = int(np.argmin(ties))
        return Heading(float(headings[k]), float(pred.max_opening[k]), float(to_target[k]),
                       float(pred.travel_m[k]), LIMITS[int(pred.limit_index[k])],
                       float(room[k]) - self.room_m, recovering)

    def _reach_room(self, openings: np.ndarray, theta3s: np.ndarray, headings: np.ndarray,
                    margin_m: float | None = None) -> np.ndarray:
        """Per candidate: the straight travel before the platform point comes within
        `margin_m` (default `reach_margin_m`) of the arm's workspace edge (0 where it already
        is)."""
        margin = self.reach_margin_m if margin_m is None else margin_m
        out = np.zeros(headings.shape)
        for k, h in enumerate(headings):
            x, y = _platform_xy(self.model, float(openings[k]), float(theta3s[k]), float(h))
            out[k] = _travel_to_margin(self.model, x, y, float(h), margin)
        return out

    def _margin_ahead(self, opening: float, theta3: float, heading: float) -> float:
        x, y = _platform_xy(self.model, float(opening), float(theta3), float(heading))
        return self.model.workspace_margin_m(x - self.replan_step_m * math.sin(heading),
                                             y + self.replan_step_m * math.cos(heading))

    def _clearances(self, heading: float, headings: np.ndarray, openings: np.ndarray,
                    theta3s: np.ndarray, travels: np.ndarray,
                    candidates: np.ndarray) -> np.ndarray:
        """(candidates, 3): the clearance (`FreeSpace.clearance_m`) of the footprint one step
        and up to `lookahead_m` along each candidate's arc, and its least distance one step
        along (-inf: not a candidate). The arc is what the base drives on: the sequencer turns
        at the candidate's curvature (its turn over one re-planning step) until it chooses
        again, and a late choice or a stop keeps it turning on that arc."""
        space = self.free_space
        out = np.full(headings.shape + (3,), -np.inf)
        ahead_m = ((self.replan_step_m, 1.0), (space.lookahead_m, 0.0),
                   (0.5 * space.lookahead_m, 1.0), (space.lookahead_m, 1.0))
        for k in np.flatnonzero(candidates):
            h = float(headings[k])
            near = (float(openings[k]), float(theta3s[k]))
            curvature = (h - heading) / self.replan_step_m
            cx, cy = _platform_xy(self.model, near[0], near[1], h)
            # the candidate's state is turned onto h; its step runs straight, then the arc
            first = min(self.replan_step_m, float(travels[k]))
            sx, sy = cx - first * math.sin(h), cy + first * math.cos(h)
            least = math.inf
            for j, (ahead, bend) in enumerate(ahead_m):
                ahead = min(ahead, float(travels[k]))
                px, py, ph = arc_platform_pose(sx, sy, h, bend * curvature,
                                           max(0.0, ahead - first), self.mount_m)
                sol = self.model.inverse(px, py, ph, near=near)
                wall, leaf = space.distances_m(px, py, ph, near[0] if sol is None else sol[0])
                least = min(least, wall - space.wall_m, leaf - space.leaf_m)
                if j == 0:
                    out[k, 0] = least
                    out[k, 2] = min(wall, leaf)
            out[k, 1] = least
        return out

    def _free(self, opening: float, theta3: float, heading: float, headings: np.ndarray,
              openings: np.ndarray, theta3s: np.ndarray, travels: np.ndarray,
              candidates: np.ndarray) -> np.ndarray:
        """Of the `candidates`, those that keep the free space's margins one step and
        `lookahead_m` ahead, or come no closer than the base already is; where none does (a
        drive that must pass inside the margin), the clearest of those whose next step still
        touches nothing."""
        space = self.free_space
        x, y = _platform_xy(self.model, opening, theta3, heading)
        now = space.clearance_m(x, y, heading, opening)
        clear = self._clearances(heading, headings, openings, theta3s, travels, candidates)
        least = clear[:, :2].min(axis=1)
        ok = least >= min(0.0, now) - 1e-6
        if ok.any():
            return ok
        untouched = clear[:, 2] > 0.0
        if not untouched.any():
            return ok
        best = float(np.max(least[untouched]))
        return untouched & (least >= best - 1e-6)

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


def _travel_to_margin(model, x: float, y: float, heading: float, margin_m: float) -> float:
    """Straight travel from platform point (x, y) along `heading` before the point is within
    `margin_m` of the arm's workspace edge (`workspace_margin_m`; 0 if it already is)."""
    if model.workspace_margin_m(x, y) < margin_m:
        return 0.0
    ux, uy = -math.sin(heading), math.cos(heading)
    if model.kind == 'drawer':         # |x + s ux| reaches arm_m - margin
        if abs(ux) < 1e-12:
            return math.inf
        return max((math.copysign(model.arm.arm_m - margin_m, ux) - x) / ux, 0.0)
    b = x * ux + y * uy
    rr = x * x + y * y
    outer = model.outer_m - margin_m
    travel = -b + math.sqrt(max(b * b - (rr - outer * outer), 0.0))
    inner = model.inner_m + margin_m
    disc = b * b - (rr - inner * inner)
    if disc >= 0.0 and b < 0.0:
        travel = min(travel, max(-b - math.sqrt(disc), 0.0))
    return travel


def arc_platform_pose(x_m: float, y_m: float, heading: float, curvature_per_m: float,
                  travel_m: float, mount_m: tuple[float, float]) -> tuple[float, float, float]:
    """The platform pose (x, y, phi) after the base's turning point drove `travel_m` on an arc
    of `curvature_per_m` (CCW positive) from platform pose (x, y, heading), the platform point
    sitting at `mount_m` in the base frame (x forward, y left) from the turning point."""
    turn = curvature_per_m * travel_m
    if abs(turn) < 1e-9:
        fwd, left = travel_m, 0.5 * turn * travel_m
    else:
        fwd = math.sin(turn) / curvature_per_m
        left = (1.0 - math.cos(turn)) / curvature_per_m
    sx, sy = _swing(heading, turn, mount_m)
    # base x (forward) is (-sin h, cos h) in the door frame, base y (left) is (-cos h, -sin h)
    return (x_m + sx - fwd * math.sin(heading) - left * math.cos(heading),
            y_m + sy + fwd * math.cos(heading) - left * math.sin(heading), heading + turn)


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
                    mount_m: tuple[float, float] = (0.0, 0.0), room_m: float = 0.0,
                    free_space: FreeSpace | None = None,
                    reach_margin_m: float = 0.0) -> CorrectedResult:
    """Simulate the re-planned drive from the grasp at (theta3_0, gamma) to the target opening
    (each step: turn onto the chosen heading, swinging the platform point by `mount_m`, then
    drive straight), under the corrector's guards `room_m`, `free_space` and
    `reach_margin_m`."""
    corrector = CourseCorrector(model, target, replan_step_m, max_curvature_per_m, headings,
                                mount_m, room_m, free_space, reach_margin_m)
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
        if (choice.predicted_max <= opening + 1e-9 and not choice.recovering) \
                or choice.room_m <= 0.0:
            limit = choice.limit
            break
        if np.isfinite(choice.travel_to_target_m) and \
                choice.travel_to_target_m <= replan_step_m:
            step, final = choice.travel_to_target_m, True
        elif choice.room_m <= replan_step_m:
            step, final = choice.room_m, True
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
