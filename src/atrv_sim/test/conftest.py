"""Shared fixtures of the world-validation tests."""

from pathlib import Path

import pytest

from atrv_sim.world import load_object_profile, load_robot_geometry
from door_opening_behavior.kinematics import ArmGeometry, load_objects

CONFIG = Path(__file__).resolve().parents[3] / 'config'


@pytest.fixture(scope='module')
def human_case():
    """(robot geometry, human-door profile, kinematic model) from the repository's config."""
    robot = load_robot_geometry(str(CONFIG / 'robot.yaml'))
    obj = load_object_profile(str(CONFIG / 'doors.yaml'), 'human')
    model = load_objects(CONFIG / 'doors.yaml')['human'].model(ArmGeometry(robot.arm_m,
                                                                           robot.hand_m))
    return robot, obj, model
