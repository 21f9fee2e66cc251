"""The trial's scene (scene.py): the leaf, wall and path where the door frame and the plan put
them, in odom, and their MarkerArray form."""

from __future__ import annotations

import math

import pytest

from atrv_common.config_files import config_file
from atrv_common.profiles import load_objects
from door_opening_behavior import scene
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_robot

OBJECTS = load_objects(config_file('doors.yaml'))
ROBOT = load_robot(config_file('robot.yaml'))
DOOR = Pose2D(1.0, -1.5, 0.4)


def _in_door(point: tuple[float, float]) -> Pose2D:
    return Pose2D(point[0], point[1], 0.0).relative_to(DOOR)


@pytest.mark.parametrize('name, sign', [('human', 1.0), ('human_left', -1.0)])
def test_the_leaf_swings_about_the_hinge_toward_the_robot(name, sign):
    profile = OBJECTS[name]
    shut = [_in_door(p) for p in scene.leaf_outline(profile, DOOR, 0.0)]
    # shut: the face on the wall line (door frame Y = 0), from the hinge to the leaf's width
    # on the handle's side (+X right-hinged, -X left-hinged), the thickness behind it
    assert sorted(round(sign * p.x_m, 6) for p in shut) == pytest.approx(
        [0.0, 0.0, profile.leaf_width_m, profile.leaf_width_m])
    assert {round(p.y_m, 6) for p in shut} == {0.0, round(-profile.leaf_thickness_m, 6)}
    opened = [_in_door(p) for p in scene.leaf_outline(profile, DOOR, math.radians(90.0))]
    # at 90 deg the face runs along +Y (toward the robot) from the hinge
    assert max(p.y_m for p in opened) == pytest.approx(profile.leaf_width_m)
    face = [p for p in opened if abs(p.x_m) < 1e-9]
    assert len(face) == 2


def test_a_drawer_front_slides_along_the_pull_direction():
    profile = OBJECTS['drawer']
    shut = [_in_door(p) for p in scene.leaf_outline(profile, DOOR, 0.0)]
    pulled = [_in_door(p) for p in scene.leaf_outline(profile, DOOR, 0.3)]
    for a, b in zip(shut, pulled):
        assert b.x_m == pytest.approx(a.x_m) and b.y_m - a.y_m == pytest.approx(0.3)


def test_the_wall_leaves_the_opening_free():
    profile = OBJECTS['human']
    segments = [[_in_door(p) for p in seg] for seg in scene.wall_segments(profile, DOOR)]
    assert all(abs(p.y_m) < 1e-9 for seg in segments for p in seg)
    spans = sorted(sorted(p.x_m for p in seg) for seg in segments)
    assert spans[0][1] == pytest.approx(0.0)                       # up to the hinge
    assert spans[1][0] == pytest.approx(profile.leaf_width_m)      # from the leaf's edge


@pytest.mark.parametrize('name, course', [('human', False), ('human', True),
                                          ('human_left', False), ('drawer', False)])
def test_the_plan_gives_back_its_door_and_its_drive(name, course):
    profile = OBJECTS[name]
    plan = plan_trial(profile, ROBOT, DOOR, None, None, speed_mps=1.0, accel_mps2=1.0,
                      course_correction=course)
    door = scene.door_in_odom_of(profile, ROBOT, plan.grasp_pose, plan.theta3_0_rad,
                                 plan.gamma_rad)
    assert door.distance_to(DOOR) < 1e-9
    assert math.remainder(door.yaw_rad - DOOR.yaw_rad, math.tau) == pytest.approx(0.0, abs=1e-9)
    path = plan.drive_path
    assert path[0].distance_to(plan.grasp_pose) < 0.05
    if course:
        assert len(path) > 10       # the model's corrected curve
    else:
        assert len(path) == 2       # a straight line along the base's heading at the grasp
        ahead = path[1].relative_to(path[0])
        assert ahead.x_m > 0.1 and ahead.y_m == pytest.approx(0.0, abs=1e-9)


def test_markers_say_what_the_trial_knows():
    profile = OBJECTS['human']
    plan = plan_trial(profile, ROBOT, DOOR, None, None, speed_mps=1.0, accel_mps2=1.0)
    markers = scene.scene_markers(profile, DOOR, opening=math.radians(40.0),
                                  drive_path=plan.drive_path,
                                  predicted_opening=plan.predicted_max_opening,
                                  reached_opening=math.radians(42.0))
    by_ns = {}
    for m in markers:
        by_ns.setdefault(m.ns, []).append(m)
    assert set(by_ns) == {scene.HINGE, scene.WALL, scene.LEAF, scene.PATH, scene.PREDICTED,
                          scene.REACHED, scene.LABEL}
    hinge = by_ns[scene.HINGE][0]
    assert (hinge.x_m, hinge.y_m, hinge.yaw_rad) == pytest.approx((DOOR.x_m, DOOR.y_m,
                                                                   DOOR.yaw_rad))
    leaf = by_ns[scene.LEAF][0]
    assert leaf.yaw_rad == pytest.approx(DOOR.yaw_rad + math.radians(40.0))
    assert leaf.scale[0] == pytest.approx(profile.leaf_width_m)
    assert 'estimate 40.0 deg' in by_ns[scene.LABEL][0].text
    assert 'reached 42.0 deg' in by_ns[scene.LABEL][0].text
    # no estimate yet: the leaf is shut and no reached outline is drawn
    shut = scene.scene_markers(profile, DOOR, opening=None)
    assert {m.ns for m in shut} == {scene.HINGE, scene.WALL, scene.LEAF, scene.LABEL}
    assert next(m for m in shut if m.ns == scene.LEAF).yaw_rad == pytest.approx(DOOR.yaw_rad)


def test_marker_array_starts_by_clearing_the_last_scene():
    visualization_msgs = pytest.importorskip('visualization_msgs.msg')
    from door_opening_behavior.conversions import marker_array

    profile = OBJECTS['human']
    markers = scene.scene_markers(profile, DOOR, opening=0.5, reached_opening=0.5)
    msg = marker_array(markers)
    Marker = visualization_msgs.Marker
    assert msg.markers[0].action == Marker.DELETEALL
    assert [m.ns for m in msg.markers[1:]] == [m.ns for m in markers]
    leaf = next(m for m in msg.markers if m.ns == scene.LEAF)
    assert leaf.type == Marker.CUBE and leaf.header.frame_id == 'odom'
    yaw = 2 * math.atan2(leaf.pose.orientation.z, leaf.pose.orientation.w)
    assert yaw == pytest.approx(DOOR.yaw_rad + 0.5)
    reached = next(m for m in msg.markers if m.ns == scene.REACHED)
    assert reached.type == Marker.LINE_STRIP and len(reached.points) == 5
