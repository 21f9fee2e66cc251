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
