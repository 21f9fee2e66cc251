"""The trial's scene for a 3D viewer and the top-down replay, as plain markers in odom (ROS-free).

What the robot believes about the world during a trial: the wall, the door leaf (or drawer
front) at the estimated opening, the planned drive-away path, and outlines of the leaf at the
predicted and at the reached opening. door_opener publishes it as a visualization_msgs
MarkerArray (`conversions.marker_array`); `door_trials analyze` draws the same geometry in its
top-down picture. The door's pose follows from the plan alone (the grasp pose and the start
angles: `door_estimator.door_pose_from_grasp`), so a trial from the operator's grasp shows the
door it inferred.

Frames: the door frame has its origin on the hinge axis, X along the closed door toward the
handle (-X for a left hinge), Y toward the robot; a drawer's origin is on the handle's slide
line at the closed front, Y the pull direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from atrv_common.profiles import ObjectProfile
from door_opening_behavior.approach import Pose2D

Point = tuple[float, float, float]
Rgba = tuple[float, float, float, float]

CUBE, CYLINDER, LINE_STRIP, TEXT = 'cube', 'cylinder', 'line_strip', 'text'
FRAME = 'odom'
# Namespaces of the markers; the hinge marker's pose is the door frame in odom.
HINGE, WALL, LEAF, PATH, PREDICTED, REACHED, LABEL = (
    'hinge', 'wall', 'leaf', 'planned_path', 'predicted_opening', 'reached_opening', 'label')
WALL_EXTENT_M = 1.5          # how far the wall is drawn beyond the opening on either side
WALL_HEIGHT_M = 2.0
LINE_WIDTH_M = 0.02
COLOURS: dict[str, Rgba] = {
    WALL: (0.55, 0.55, 0.55, 1.0), LEAF: (0.6, 0.4, 0.2, 0.9), HINGE: (0.2, 0.2, 0.2, 1.0),
    PATH: (1.0, 0.55, 0.0, 1.0), PREDICTED: (0.1, 0.7, 0.2, 1.0),
    REACHED: (0.15, 0.35, 0.9, 1.0), LABEL: (1.0, 1.0, 1.0, 1.0)}


@dataclass(frozen=True)
class SceneMarker:
    """One marker: a shape at a pose (odom; yaw about +Z) or a line strip through `points`."""

    ns: str
    marker_id: int
    kind: str
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    yaw_rad: float = 0.0
    scale: Point = (1.0, 1.0, 1.0)
    rgba: Rgba = (1.0, 1.0, 1.0, 1.0)
    points: tuple[Point, ...] = ()
    text: str = ''


def _sign(profile: ObjectProfile) -> float:
    return -1.0 if profile.hinge_side == 'left' else 1.0


def _leaf_size(profile: ObjectProfile) -> tuple[float, float, float]:
    """(width, thickness, height) of the moving part: a door's leaf or a drawer's front."""
    if profile.kind == 'drawer':
        return (profile.front_width_m or 0.4, profile.front_thickness_m or 0.02,
                profile.front_height_m or 0.2)
    return (profile.leaf_width_m or profile.radius_m or 0.9, profile.leaf_thickness_m or 0.04,
            profile.leaf_height_m or WALL_HEIGHT_M)


def leaf_pose(profile: ObjectProfile, door_in_odom: Pose2D, opening: float) -> Pose2D:
    """The centre of the leaf's (front's) face line and its direction in odom at `opening`
    (rad for a door, m for a drawer)."""
    width, _, _ = _leaf_size(profile)
    if profile.kind == 'drawer':
        return door_in_odom.compose(Pose2D(0.0, opening, 0.0))
    sign = _sign(profile)
    angle = sign * opening
    local = Pose2D(sign * width / 2 * math.cos(opening), width / 2 * math.sin(opening), angle)
    return door_in_odom.compose(local)


def leaf_outline(profile: ObjectProfile, door_in_odom: Pose2D,
                 opening: float) -> list[tuple[float, float]]:
    """The leaf's (front's) footprint in odom, four corners: its face toward the robot and
    its thickness behind it."""
    width, thick, _ = _leaf_size(profile)
    centre = leaf_pose(profile, door_in_odom, opening)
    corners = ((-width / 2, 0.0), (width / 2, 0.0), (width / 2, -thick), (-width / 2, -thick))
    out = []
    for cx, cy in corners:
        p = centre.compose(Pose2D(cx, cy, 0.0))
        out.append((p.x_m, p.y_m))
    return out


def wall_segments(profile: ObjectProfile, door_in_odom: Pose2D,
                  extent_m: float = WALL_EXTENT_M) -> list[tuple[tuple[float, float], ...]]:
    """The wall's face line (the door frame's X axis) on either side of the opening, in odom."""
    width, _, _ = _leaf_size(profile)
    if profile.kind == 'drawer':
        spans = ((-width / 2 - extent_m, -width / 2), (width / 2, width / 2 + extent_m))
    else:
        sign = _sign(profile)
        spans = ((-sign * extent_m, 0.0), (sign * width, sign * (width + extent_m)))
    out = []
    for a, b in spans:
        pa, pb = door_in_odom.compose(Pose2D(a, 0.0, 0.0)), door_in_odom.compose(
            Pose2D(b, 0.0, 0.0))
        out.append(((pa.x_m, pa.y_m), (pb.x_m, pb.y_m)))
    return out


def _outline_strip(ns: str, profile: ObjectProfile, door_in_odom: Pose2D, opening: float,
                   z_m: float) -> SceneMarker:
    corners = leaf_outline(profile, door_in_odom, opening)
    points = tuple((x, y, z_m) for x, y in corners + corners[:1])
    return SceneMarker(ns, 0, LINE_STRIP, scale=(LINE_WIDTH_M, 0.0, 0.0), rgba=COLOURS[ns],
                       points=points)


def _opening_text(profile: ObjectProfile, value: float) -> str:
    return f'{value * 100:.1f} cm' if profile.kind == 'drawer' else \
        f'{math.degrees(value):.1f} deg'


def scene_markers(profile: ObjectProfile, door_in_odom: Pose2D, *,
                  opening: float | None, drive_path: tuple[Pose2D, ...] = (),
                  predicted_opening: float | None = None,
                  reached_opening: float | None = None) -> list[SceneMarker]:
    """The scene's markers: hinge (its pose is the door frame), wall, the leaf at `opening`
    (shut when None), the planned path, the predicted and reached openings as outlines, and a
    label saying the three numbers."""
    width, thick, height = _leaf_size(profile)
    markers = [SceneMarker(HINGE, 0, CYLINDER, door_in_odom.x_m, door_in_odom.y_m,
                           WALL_HEIGHT_M / 2, door_in_odom.yaw_rad,
                           (0.04, 0.04, WALL_HEIGHT_M), COLOURS[HINGE])]
    for i, (a, b) in enumerate(wall_segments(profile, door_in_odom)):
        length = math.dist(a, b)
        yaw = math.atan2(b[1] - a[1], b[0] - a[0])
        back = Pose2D((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, yaw).compose(
            Pose2D(0.0, -0.05, 0.0))     # the wall's face on the door frame's X axis
        markers.append(SceneMarker(WALL, i, CUBE, back.x_m, back.y_m, WALL_HEIGHT_M / 2, yaw,
                                   (length, 0.1, WALL_HEIGHT_M), COLOURS[WALL]))
    leaf = leaf_pose(profile, door_in_odom, opening or 0.0).compose(Pose2D(0.0, -thick / 2,
                                                                           0.0))
    z = height / 2 if profile.kind == 'door' else profile.handle_height_m
    markers.append(SceneMarker(LEAF, 0, CUBE, leaf.x_m, leaf.y_m, z, leaf.yaw_rad,
                               (width, thick, height), COLOURS[LEAF]))
    if len(drive_path) >= 2:
        z_path = 0.01
        markers.append(SceneMarker(PATH, 0, LINE_STRIP, scale=(LINE_WIDTH_M * 2, 0.0, 0.0),
                                   rgba=COLOURS[PATH],
                                   points=tuple((p.x_m, p.y_m, z_path) for p in drive_path)))
    z_outline = profile.handle_height_m
    if predicted_opening is not None and math.isfinite(predicted_opening):
        markers.append(_outline_strip(PREDICTED, profile, door_in_odom, predicted_opening,
                                      z_outline))
    if reached_opening is not None and math.isfinite(reached_opening):
        markers.append(_outline_strip(REACHED, profile, door_in_odom, reached_opening,
                                      z_outline + 0.02))
    words = [f'estimate {_opening_text(profile, opening)}' if opening is not None else 'shut']
    if predicted_opening is not None:
        words.append(f'predicted {_opening_text(profile, predicted_opening)}')
    if reached_opening is not None:
        words.append(f'reached {_opening_text(profile, reached_opening)}')
    markers.append(SceneMarker(LABEL, 0, TEXT, door_in_odom.x_m, door_in_odom.y_m,
                               WALL_HEIGHT_M + 0.2, 0.0, (0.0, 0.0, 0.12), COLOURS[LABEL],
                               text=', '.join(words)))
    return markers


def door_in_odom_of(profile: ObjectProfile, robot, grasp_pose: Pose2D, theta3_0_rad: float,
                    gamma_rad: float) -> Pose2D:
    """The door frame in odom of a plan: the inverse of its grasp pose (door_estimator)."""
    from door_opening_behavior.door_estimator import door_pose_from_grasp

    return door_pose_from_grasp(profile, robot, grasp_pose, gamma_rad - theta3_0_rad,
                                theta3_0_rad)

