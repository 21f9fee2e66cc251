"""Acceptance subset: the simulated straight pull matches the kinematic prediction (the paper's
Section IV.B) on the human door within the paper's own simulation deviation (4.2 deg).

Clutches open, base driven slowly along a straight line by its plant (what the rFLEX emulator
does for the bridge); MuJoCo only, faster than real time. The same experiment over the rFLEX pty
is test_sim_validation_rflex.py. The full 48-case grid with the table and max/std deviations is
bench/bench_sim_validation.py (--drive rflex for the wire path)."""

import dataclasses
import math

import pytest

from atrv_common.profiles import load_objects, load_robot_geometry
from atrv_sim.world import World, grasp_start_pose
from atrv_trials.sim_validation import PAPER_SIM_DEVIATION_DEG, straight_pull

ROBOT = load_robot_geometry()
OBJECTS = load_objects()
HUMAN = OBJECTS['human']
PAPER_MAX_DEVIATION_RAD = math.radians(PAPER_SIM_DEVIATION_DEG['human'][0])


@pytest.fixture(scope='module')
def human(human_case):
    robot, obj, model = human_case
    return robot, obj, model, World(robot, obj)


@pytest.mark.parametrize('theta3_deg,gamma_deg', [(0, 0), (0, 60), (30, 30), (90, 0)])
def test_straight_pull_matches_the_kinematics(human, theta3_deg, gamma_deg):
    robot, obj, model, world = human
    theta3, gamma = math.radians(theta3_deg), math.radians(gamma_deg)
    predicted = model.predict_straight(theta3, gamma)
    result = straight_pull(robot, obj, theta3, gamma, speed_mps=0.05, world=world)
    assert not result.door_collision, result.collisions
    assert result.end_reason in ('breakaway', 'stall')
    deviation = result.max_opening_attached - predicted.max_opening
    assert abs(deviation) <= PAPER_MAX_DEVIATION_RAD, math.degrees(deviation)
    if result.end_reason == 'breakaway':   # momentum: released, the door swings on
        assert result.max_opening > result.max_opening_attached + math.radians(1.0)


def test_start_pose_inside_the_wall_is_reported_not_simulated(human):
    robot, obj, _model, world = human
    start = grasp_start_pose(robot, obj, math.radians(90), math.radians(90))
    world.reset(start, 0.0)
    assert any(part == 'wall' for part, _ in world.collisions)
    result = straight_pull(robot, obj, math.radians(90), math.radians(90), world=world)
    assert result.start_collision and result.end_reason == 'start_collision'


def test_door_base_collision_is_reported():
    # theta3(0) = 0, gamma = 90 deg on the human door: the leaf swings into the ATRV
    result = straight_pull(ROBOT, HUMAN, 0.0, math.radians(90.0), speed_mps=0.1)
    assert ('door', 'base') in result.collisions


def test_drawer_opens_along_its_slide_within_its_travel():
    drawer = OBJECTS['drawer']
    result = straight_pull(ROBOT, drawer, 0.0, 0.0, speed_mps=0.1)
    assert 0.25 < result.max_opening_attached <= drawer.travel_m + 1e-3


def test_mirrored_door_opens_toward_the_robot_too():
    left = dataclasses.replace(HUMAN, hinge_side='left')
    right = straight_pull(ROBOT, HUMAN, 0.0, math.radians(30.0), speed_mps=0.1)
    mirrored = straight_pull(ROBOT, left, 0.0, math.radians(30.0), speed_mps=0.1)
    assert mirrored.max_opening_attached == pytest.approx(right.max_opening_attached,
                                                          abs=math.radians(0.5))
    assert mirrored.max_opening_attached > math.radians(30.0)
