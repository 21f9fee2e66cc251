"""The course-corrected drive: never worse than straight, stays in the workspace, bounded turn."""

import math

import numpy as np
import pytest

from atrv_common.profiles import load_objects
from door_opening_behavior import corrected as C
from door_opening_behavior import kinematics as K

OBJECTS = load_objects()
ARM = K.load_robot().arm


@pytest.mark.parametrize('name', ['cabinet', 'human', 'cage', 'drawer'])
def test_corrected_is_never_worse_than_straight_on_the_paper_poses(name):
    model = K.model_for(OBJECTS[name], ARM)
    rows = C.compare_paper_poses(model)
    assert len(rows) == 16
    for r in rows:
        if r.straight.success:
            assert r.corrected.success, (r.theta3_0_rad, r.gamma_rad)
        else:
            assert r.corrected.max_opening >= r.straight.max_opening - 1e-6
    straight = sum(r.straight.success for r in rows)
    corrected = sum(r.corrected.success for r in rows)
    if name in ('human', 'cage'):
        assert corrected >= straight + 5     # the point of correcting the course


def test_corrected_path_stays_in_the_workspace_with_bounded_curvature():
    model = K.model_for(OBJECTS['human'], ARM)
    result = C.corrected_drive(model, 0.0, 0.0, max_curvature_per_m=2.0, replan_step_m=0.02)
    assert result.success and result.limit == C.LIMIT_TARGET
    assert result.max_opening == pytest.approx(model.success_rad)
    rows = result.path
    travel, x, y, phi, opening, theta3 = rows.T
    assert np.all(np.diff(travel) > 0)
    steps = np.hypot(np.diff(x), np.diff(y))
    assert steps == pytest.approx(np.diff(travel))
    assert np.all(np.abs(np.diff(phi)) <= 2.0 * 0.02 + 1e-12)
    for row in rows:
        assert model.workspace_margin_m(row[1], row[2]) >= -1e-9
        px, py, _ = model.forward(row[4], row[5], row[3] - row[4] - row[5])
        assert (px, py) == pytest.approx((row[1], row[2]), abs=1e-9)
    assert np.all(np.diff(opening) >= -1e-9)     # the door only opens on the way


def test_straight_failure_pulls_through_with_correction():
    # The human door from theta3 = 0, gamma = 0 stretches the arm at 38 deg when driven straight.
    model = K.model_for(OBJECTS['human'], ARM)
    assert not model.predict_straight(0.0, 0.0).success
    assert C.corrected_drive(model, 0.0, 0.0).success


def test_corrector_never_picks_a_slower_heading_than_holding_course():
    model = K.model_for(OBJECTS['drawer'], ARM)
    corrector = C.CourseCorrector(model)
    choice = corrector.choose(0.0, 0.0, 0.0)
    # Holding course from theta3 = 0 pulls the drawer 1:1: 0.4335 m of travel to 75 %.
    hold = model.straight_from(0.0, 0.0, 0.0)
    assert float(hold.success_travel_m) == pytest.approx(0.75 * 0.578)
    assert choice.travel_to_target_m <= float(hold.success_travel_m) + 1e-12
    assert abs(choice.heading_rad) <= corrector.max_turn_rad + 1e-12


def test_custom_target_and_bad_settings():
    model = K.model_for(OBJECTS['human'], ARM)
    result = C.corrected_drive(model, math.radians(30), math.radians(30),
                               target=math.radians(60))
    assert result.success and result.max_opening == pytest.approx(math.radians(60), abs=1e-6)
    with pytest.raises(ValueError):
        C.CourseCorrector(model, replan_step_m=0.0)


ROBOT = K.load_robot()


def _guarded(name: str):
    from door_opening_behavior.door_estimator import course_guards

    profile = OBJECTS[name]
    model = K.model_for(profile, ARM)
    return model, course_guards(model, ROBOT, profile.leaf_width_m)


def _guarded_drive(name: str, t3: float, g: float):
    from door_opening_behavior.door_estimator import guarded_drive

    return guarded_drive(OBJECTS[name], ROBOT, t3, g)


def _reachable(model):
    from door_opening_behavior.door_estimator import unreachable_reason

    return [(t3, g) for t3 in C.PAPER_ANGLES_RAD for g in C.PAPER_ANGLES_RAD
            if unreachable_reason(model, ROBOT, t3, g) is None]


def test_free_space_clearance_measures_the_wall_and_the_leaf():
    space = C.FreeSpace(ROBOT, wall_m=0.05, leaf_width_m=0.93, leaf_m=0.05)
    # the base square to the wall, its rear 1 m out, facing away (platform heading 0 = +Y);
    # platform point to the rear edge: the footprint's half length less the mount's offset
    to_rear = ROBOT.footprint_length_m / 2 + ROBOT.mount_x_m
    assert space.clearance_m(3.0, 1.0 + to_rear, 0.0, 0.3) == pytest.approx(1.0 - 0.05)
    # over the doorway, its rear 0.5 m out, with the leaf swung through it
    assert space.clearance_m(0.0, 0.5 + to_rear, 0.0, math.pi / 2) == pytest.approx(-0.05)
    # beside the leaf at 90 deg: the gap from the leaf less its margin
    side = ROBOT.footprint_width_m / 2
    assert space.clearance_m(0.3 + side, 0.5 + to_rear, 0.0, math.pi / 2) == pytest.approx(
        0.3 - 0.05)


def test_arc_platform_follows_the_base_turning_about_its_own_point():
    """The platform point 0.45 m behind a base that drives a quarter circle of radius 0.5 m to
    the left (CCW) from heading 0 (+Y): the base ends 0.5 m along +Y and 0.5 m toward -X,
    turned by pi/2, the platform 0.45 m behind it along its new heading."""
    mount = (ROBOT.mount_x_m, ROBOT.mount_y_m)
    x, y, phi = C.arc_platform_pose(0.0, 0.0, 0.0, 2.0, math.pi / 4, mount)
    assert ROBOT.mount_y_m == 0.0
    end_base = (-0.5, -ROBOT.mount_x_m + 0.5)        # base_link starts mount_x_m ahead, on +Y
    assert phi == pytest.approx(math.pi / 2)
    assert (x, y) == pytest.approx((end_base[0] - ROBOT.mount_x_m, end_base[1]), abs=1e-12)
    assert C.arc_platform_pose(0.1, 0.2, 0.3, 0.0, 0.5, mount) == pytest.approx(
        (0.1 - 0.5 * math.sin(0.3), 0.2 + 0.5 * math.cos(0.3), 0.3))


def test_the_free_space_look_ahead_follows_the_turn_the_base_is_on():
    """Next to the wall, the base's hardest turn toward it keeps clear along a straight line
    for the look-ahead, but not along the arc it drives: the corrector judges it by the arc."""
    model, guards = _guarded('human')
    corrector = C.CourseCorrector(model, math.inf, **guards)
    space = guards['free_space']
    # the platform heading 100 deg: the base runs along the wall, 0.25 m from it, toward the hinge
    heading = math.radians(100.0)
    opening, theta3 = 0.3, -0.6
    x, y = C._platform_xy(model, opening, theta3, heading)
    headings = heading + corrector._offsets
    openings, theta3s = corrector._swung_states(opening, theta3, heading)
    k = len(headings) - 1                                   # the hardest left (CCW) turn
    travels = np.full(headings.shape, 5.0)
    candidate = np.zeros(headings.shape, bool)
    candidate[k] = True
    clear = corrector._clearances(heading, headings, openings, theta3s, travels, candidate)
    h = float(headings[k])
    cx, cy = C._platform_xy(model, float(openings[k]), float(theta3s[k]), h)
    ahead = space.lookahead_m
    straight = space.clearance_m(cx - ahead * math.sin(h), cy + ahead * math.cos(h), h,
                                 float(openings[k]))
    assert straight > 0.0
    assert clear[k, 1] < 0.0
    assert np.all(np.isinf(clear[:k, 1]))                   # only candidates are judged


def test_travel_to_the_reach_margin_ends_that_margin_inside_the_workspace():
    model = K.model_for(OBJECTS['human'], ARM)
    x, y, phi = model.start_pose(0.0, math.radians(30))
    travel = C._travel_to_margin(model, x, y, phi, 0.06)
    end = (x - travel * math.sin(phi), y + travel * math.cos(phi))
    assert 0.0 < travel < model.predict_straight(0.0, math.radians(30)).travel_m
    assert model.workspace_margin_m(*end) == pytest.approx(0.06, abs=1e-9)
    assert C._travel_to_margin(model, *end, phi, 0.07) == 0.0


@pytest.mark.parametrize('name', ['human', 'cage'])
def test_the_guarded_drive_keeps_its_reach_margin_and_the_base_clear(name):
    """From every reachable paper pose: the platform point stays the reach margin inside the
    workspace (or no closer than it started), and the footprint never touches the wall or the
    leaf and, on the human door, keeps its margins (or comes no closer than at the start) to
    within 45 mm: from 0/60 the base passes between the wall and the opening leaf, where every
    heading comes closer to one of them (it stays 45 mm from the wall, 60 mm from the leaf)."""
    model, guards = _guarded(name)
    space, margin = guards['free_space'], guards['reach_margin_m']
    for t3, g in _reachable(model):
        path = _guarded_drive(name, t3, g).path
        reach = [model.workspace_margin_m(r[1], r[2]) for r in path]
        clear = [space.clearance_m(r[1], r[2], r[3], r[4]) for r in path]
        assert min(reach) >= min(margin, reach[0]) - 1e-3, (t3, g)
        assert min(min(space.distances_m(r[1], r[2], r[3], r[4])) for r in path) > 0.0, (t3, g)
        if name == 'human':
            assert min(clear) >= min(0.0, clear[0]) - 0.045, (t3, g)


def test_the_guards_cost_the_human_door_the_poses_that_run_along_the_reach():
    """The poses the guarded model still opens to the success angle (docs/kinematics.md)."""
    model, _ = _guarded('human')
    opened = {(round(math.degrees(t3)), round(math.degrees(g)))
              for t3, g in _reachable(model)
              if _guarded_drive('human', t3, g).max_opening >= model.success_rad}
    assert opened == {(0, 30), (0, 60), (30, 30), (30, 60), (60, 0), (60, 30), (90, 0)}


def test_inside_the_reach_margin_a_heading_that_closes_the_door_a_little_still_leads_on():
    """The human door's 90/0 trial on the full stack at 0.5 m/s, a tick late on its turn, came
    4.9 cm from the arm's reach (the margin is 6) where every straight heading closes the door:
    the turn's swing pulls it back. The corrector recovers on a heading that climbs out of the
    margin, its room counted to the reach itself, instead of braking the drive at 42 deg."""
    model, guards = _guarded('human')
    corrector = C.CourseCorrector(model, math.inf, **guards)
    opening, theta3, heading = math.radians(41.8), math.radians(-46.3), math.radians(95.9)
    x, y = C._platform_xy(model, opening, theta3, heading)
    assert model.workspace_margin_m(x, y) < guards['reach_margin_m']
    choice = corrector.choose(opening, theta3, heading)
    assert choice.recovering and choice.limit == K.LIMIT_CLOSING
    assert choice.room_m > 0.0
    # the chosen heading, the base turned onto it, climbs out of the margin
    k = int(np.argmin(np.abs(heading + corrector._offsets - choice.heading_rad)))
    openings, theta3s = corrector._swung_states(opening, theta3, heading)
    assert corrector._margin_ahead(openings[k], theta3s[k], choice.heading_rad) > \
        model.workspace_margin_m(x, y)
    # where a straight heading still opens the door, no recovery
    assert not corrector.choose(0.0, math.radians(30), math.radians(30)).recovering
