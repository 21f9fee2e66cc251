"""The approach's stopping tolerances against what position_arm's re-aim can take up.

The approach ends near the grasp pose; position_arm then aims the magnet at the handle plate from
the pose the base reached (`plan.arm_targets_at`). A base off by the configured tolerance, in any
direction and with the heading off by its tolerance, must still get arm angles that put the
magnet on the plate: for every object's planned grasp and for the tolerances of both params
files and of door_opener's defaults. ROS-free; right-hinged objects (the mirror is test_hinge's).
"""

from __future__ import annotations

import functools
import math

import pytest
import yaml
from stack import magnet_error_m

from atrv_common.profiles import load_objects
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_robot, model_for
from door_opening_behavior.opener_params import PARAMS
from rosharness import CONFIG

OBJECTS = ('human', 'cabinet', 'cage', 'drawer')
DEFAULTS = {spec.name: spec.default for spec in PARAMS}
# A stretched arm may fall this short of the plate; the magnet pulls in the rest.
MAGNET_ON_PLATE_M = 0.005


def tolerances(source: str) -> tuple[float, float]:
    values = DEFAULTS if source == 'defaults' else \
        yaml.safe_load((CONFIG / source).read_text())['door_opener']['ros__parameters']
    return values['approach_position_tolerance_m'], values['approach_heading_tolerance_rad']


@functools.cache
def planned(name: str):
    """(plan, model, robot) of the planner's grasp with the door frame as odom."""
    robot = load_robot(CONFIG / 'robot.yaml')
    profile = load_objects(CONFIG / 'doors.yaml')[name]
    plan = plan_trial(profile, robot, Pose2D(0.0, 0.0, 0.0), None, None, speed_mps=1.0,
                      accel_mps2=1.0, max_hand_tilt_rad=DEFAULTS['max_hand_tilt_rad'])
    return plan, model_for(profile, robot.arm), robot


def magnet_miss_m(name: str, base: Pose2D) -> float | None:
    """How far the re-aimed magnet is from the shut object's plate; None if out of reach."""
    plan, model, robot = planned(name)
    targets = plan.arm_targets_at(base)
    if targets is None:
        return None
    joint = 'drawer_slide' if model.kind == 'drawer' else 'door_hinge'
    pose = {'base_x': base.x_m, 'base_y': base.y_m, 'base_yaw': base.yaw_rad, joint: 0.0,
            'base_yaw_joint': targets['base_yaw_joint'],
            'wrist_yaw_joint': targets['wrist_yaw_joint']}
    return magnet_error_m(pose, robot, model, joint)


@pytest.mark.parametrize('source', ['sim.yaml', 'hardware.yaml', 'defaults'])
@pytest.mark.parametrize('name', OBJECTS)
def test_a_base_off_by_the_approach_tolerance_still_gets_the_magnet_on_the_plate(source, name):
    position_m, heading_rad = tolerances(source)
    grasp = planned(name)[0].grasp_pose
    misses = {}
    for k in range(36):
        bearing = 2.0 * math.pi * k / 36
        for yaw in (-heading_rad, 0.0, heading_rad):
            off = Pose2D(position_m * math.cos(bearing), position_m * math.sin(bearing), yaw)
            misses[off] = magnet_miss_m(name, grasp.compose(off))
    unreachable = [off for off, miss in misses.items() if miss is None]
    assert not unreachable, (f'{len(unreachable)} of {len(misses)} out of reach, '
                             f'e.g. {unreachable[0]}')
    assert max(misses.values()) < MAGNET_ON_PLATE_M


@pytest.mark.parametrize('name', OBJECTS)
def test_three_centimetres_short_on_the_grasp_line_is_beyond_the_re_aim(name):
    """Why the tolerances are millimetres: at the planned grasp the arm is close to full
    stretch, so a base that stopped 3 cm short on the line (the approach backs into the grasp
    pose) leaves the plate out of reach or the hand tilted past max_hand_tilt_rad."""
    grasp = planned(name)[0].grasp_pose
    assert magnet_miss_m(name, grasp) < 1e-6
    assert magnet_miss_m(name, grasp.compose(Pose2D(0.03, 0.0, 0.0))) is None
