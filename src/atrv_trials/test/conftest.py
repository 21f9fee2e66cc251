"""Shared fixtures of the world-validation tests."""

import pytest

from atrv_common.config_files import config_file
from atrv_sim.world import load_object_profile, load_robot_geometry
from door_opening_behavior.kinematics import ArmGeometry, load_objects


@pytest.fixture(scope='module')
def human_case():
    """(robot geometry, human-door profile, kinematic model) from the installed config."""
    robot = load_robot_geometry(str(config_file('robot.yaml')))
    obj = load_object_profile(str(config_file('doors.yaml')), 'human')
    model = load_objects()['human'].model(ArmGeometry(robot.arm_m,
                                                                           robot.hand_m))
    return robot, obj, model
