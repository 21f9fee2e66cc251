"""Success maps, the start-pose planner and the free-space footprint checks."""

import math

import numpy as np
import pytest

from atrv_common.profiles import load_objects
from door_opening_behavior import kinematics as K
from door_opening_behavior import planner as P

ROBOT = K.load_robot()
OBJECTS = load_objects()
HUMAN = K.model_for(OBJECTS['human'], ROBOT.arm)
DEG = math.radians


def test_grid_includes_both_ends_and_rejects_bad_steps():
    assert np.degrees(P.grid(DEG(30))) == pytest.approx([0, 30, 60, 90])
    assert len(P.grid(DEG(1))) == 91
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            P.grid(bad)


def test_success_map_cells_are_the_scalar_predictions():
    smap = P.success_map(HUMAN, DEG(1))
    assert smap.result.max_opening.shape == (91, 91)
    for i, j in [(0, 0), (30, 60), (90, 90), (45, 17)]:
        pred = HUMAN.predict_straight(smap.theta3_rad[i], smap.gamma_rad[j])
        assert smap.result.max_opening[i, j] == pytest.approx(pred.max_opening)
        assert bool(smap.result.success[i, j]) == pred.success
    assert np.all(smap.result.success == (smap.result.max_opening >= HUMAN.success_rad - 1e-12))


@pytest.mark.parametrize('name', ['cabinet', 'human', 'cage', 'drawer'])
def test_plan_picks_the_extreme_of_the_map(name):
    model = K.model_for(OBJECTS[name], ROBOT.arm)
    smap = P.success_map(model, DEG(2))
    best_open = P.plan(model, 'opening', DEG(2), avoid_door_hits=False)
    assert best_open.prediction.max_opening == pytest.approx(smap.result.max_opening.max())
    fastest = P.plan(model, 'time', DEG(2), avoid_door_hits=False, margin=0.0)
    assert fastest.prediction.success
    travel = np.where(smap.result.success, smap.result.success_travel_m, np.inf)
    assert fastest.drive_m == pytest.approx(np.nanmin(travel))
    assert fastest.drive_m <= best_open.prediction.success_travel_m + 1e-12


@pytest.mark.parametrize('name', ['cabinet', 'human', 'cage', 'drawer'])
def test_default_plan_keeps_a_margin_and_the_door_clear_of_the_base(name):
    model = K.model_for(OBJECTS[name], ROBOT.arm)
    plan = P.plan(model, 'time', DEG(2), robot=ROBOT)
    margin = DEG(5) if model.kind == 'door' else 0.03
    assert plan.prediction.max_opening >= model.success_rad + margin
    bare = P.plan(model, 'time', DEG(2), avoid_door_hits=False, margin=0.0)
    assert plan.drive_m >= bare.drive_m - 1e-12
    if model.kind == 'door':
        assert not P.door_sweep_hits_base(model, ROBOT, plan.theta3_0_rad, plan.gamma_rad,
                                          plan.drive_m)
        # The bare fastest human-door pick drives along the wall into the door's swing.
        if name == 'human':
            assert P.door_sweep_hits_base(model, ROBOT, bare.theta3_0_rad, bare.gamma_rad,
                                          bare.drive_m)


def test_plan_rejects_unknown_objectives():
    with pytest.raises(ValueError, match='objective'):
        P.plan(HUMAN, 'fun')


def test_swept_footprint_by_hand():
    # theta3 = 0, gamma = 0: platform at (0.88, k + h + a) = (0.88, 0.587), base facing +Y with
    # its centre 0.45 m ahead of the mount; driving 1 m stretches the rectangle by 1 m.
    corners = P.swept_corners(HUMAN, ROBOT, 0.0, 0.0, 1.0)
    xs, ys = corners[:, 0], corners[:, 1]
    centre_y = 0.587 - ROBOT.mount_x_m
    assert xs.min() == pytest.approx(0.88 - 0.405) and xs.max() == pytest.approx(0.88 + 0.405)
    assert ys.min() == pytest.approx(centre_y - 0.58)
    assert ys.max() == pytest.approx(centre_y + 0.58 + 1.0)


def test_rectangle_inside_polygon_cases():
    rect = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    big = np.array([[-3, -3], [3, -3], [3, 3], [-3, 3]], dtype=float)
    assert P.rectangles_inside(rect, big)
    shifted = rect + [2.5, 0.0]
    assert not P.rectangles_inside(shifted, big)
    # An L-shaped room whose reflex corner pokes into the rectangle: corners all inside.
    ell = np.array([[-3, -3], [3, -3], [3, 3], [0.5, 3], [0.5, 0.5], [-3, 0.5]], dtype=float)
    small = np.array([[0.9, 0.9], [-2.0, 0.9], [-2.0, -2.0], [0.9, -2.0]]) + [0.0, 0.0]
    assert not P.rectangles_inside(small, ell)
    # A thin wall through the middle, its end outside the rectangle: only edge crossings tell.
    wall = np.array([[-3, -3], [3, -3], [3, 3], [0.05, 3], [0.05, -2.5], [-0.05, -2.5],
                     [-0.05, 3], [-3, 3]], dtype=float)
    tall = np.array([[1.0, 2.0], [-1.0, 2.0], [-1.0, 1.5], [1.0, 1.5]])
    assert np.all(P.points_in_polygon(tall, wall) == [True, True, True, True])
    assert not P.rectangles_inside(tall, wall)


def test_corridor_plan_keeps_the_base_inside_or_reports_none():
    hall = P.corridor(1.6)
    plan = P.plan(HUMAN, 'time', DEG(2), free_space=hall, robot=ROBOT)
    assert plan is not None and plan.prediction.success
    corners = P.swept_corners(HUMAN, ROBOT, plan.theta3_0_rad, plan.gamma_rad, plan.drive_m)
    assert np.all((corners[:, 1] >= -1e-9) & (corners[:, 1] <= 1.6 + 1e-9))
    unconstrained = P.plan(HUMAN, 'time', DEG(2))
    assert plan.feasible < unconstrained.feasible
    # Narrower than the base itself: nothing fits.
    assert P.plan(HUMAN, 'time', DEG(5), free_space=P.corridor(0.5), robot=ROBOT) is None
    with pytest.raises(ValueError):
        P.success_map(HUMAN, DEG(5), free_space=hall)   # no robot given


def test_parse_polygon():
    assert P.parse_polygon('0,0; 1,0; 1,1').shape == (3, 2)
    for bad in ('0,0;1,0', 'a,b;1,1;2,2', '0,0;1,nan;1,1', '0,0,0;1,1,1;2,2,2'):
        with pytest.raises(ValueError):
            P.parse_polygon(bad)


def _leaf_points_in_base(model, t3, g, travel, leaf):
    """Independent check: many leaf points tested against the base rectangle along the drive."""
    x0, y0, phi = model.start_pose(t3, g)
    radii = np.linspace(0.0, leaf, 60)
    for s in np.linspace(0.0, travel, 200):
        joints = model.opening_after(t3, g, s)
        corners = ROBOT.footprint(x0 - s * math.sin(g), y0 + s * math.cos(g), phi)
        pts = np.stack([radii * math.cos(joints[0]), radii * math.sin(joints[0])], axis=-1)
        if P.points_in_polygon(pts, corners).any():
            return True
    return False


@pytest.mark.parametrize('t3', [0, 30, 60, 90])
@pytest.mark.parametrize('g', [0, 30, 60, 90])
def test_door_sweep_agrees_with_a_dense_leaf_check(t3, g):
    t3, g = DEG(t3), DEG(g)
    pred = HUMAN.predict_straight(t3, g)
    fast = bool(P.door_sweep_hits_base(HUMAN, ROBOT, t3, g, pred.travel_m))
    assert fast == _leaf_points_in_base(HUMAN, t3, g, pred.travel_m, HUMAN.radius_m + 0.05)


def test_door_sweep_hits_when_driving_along_the_wall():
    # gamma = 90: the base drives toward the hinge, parallel to the wall, and the leaf swinging
    # toward the robot meets it; straight away from the handle (0, 0) it never does.
    assert P.door_sweep_hits_base(HUMAN, ROBOT, 0.0, DEG(90),
                                  HUMAN.predict_straight(0.0, DEG(90)).travel_m)
    assert not P.door_sweep_hits_base(HUMAN, ROBOT, 0.0, 0.0,
                                      HUMAN.predict_straight(0.0, 0.0).travel_m)


def test_drive_time_profiles():
    assert P.drive_time_s(1.0, 1.0, 1.0) == pytest.approx(2.0)      # ramp 0.5 m each way
    assert P.drive_time_s(0.25, 1.0, 1.0) == pytest.approx(1.0)     # triangular
    assert math.isnan(P.drive_time_s(math.nan, 1.0, 1.0))
    with pytest.raises(ValueError):
        P.drive_time_s(1.0, 0.0, 1.0)
