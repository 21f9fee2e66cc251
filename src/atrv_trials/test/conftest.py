"""Shared fixtures of the world-validation tests."""

import pytest

from atrv_common.profiles import load_object, load_robot_geometry
from door_opening_behavior.kinematics import load_robot, model_for


@pytest.fixture(scope='module')
def human_case():
    """(robot geometry, human-door profile, kinematic model) from the installed config."""
    obj = load_object('human')
    return load_robot_geometry(), obj, model_for(obj, load_robot().arm)
