"""docs/robot-setup.md names only parameters that exist, and the CAN bit rate the drivers use.

The page writes a parameter `node:name` (its section in the params files) and a robot.yaml field
`robot.yaml:group.field`; each must be declared by that node or be a field of robot.yaml.
"""

from __future__ import annotations

import re

import pytest
import yaml

from atrv_base_bridge.params import SPECS as BASE_BRIDGE
from atrv_common.profiles import read_ros_parameters
from clutch_arm_driver.driver_config import PARAM_SPECS as ARM_DRIVER
from door_opening_behavior.opener_params import PARAMS as DOOR_OPENER
from rosharness import CONFIG, REPO_ROOT

PAGE = REPO_ROOT / 'docs' / 'robot-setup.md'
REFERENCE = re.compile(r'`(base_bridge|arm_driver|door_opener|robot\.yaml):([A-Za-z0-9_.]+)`')


def _robot_fields() -> set[str]:
    params = read_ros_parameters(CONFIG / 'robot.yaml')
    return {f'{group}.{key}' for group, values in params.items() for key in values}


DECLARED = {
    'base_bridge': {s.name for s in BASE_BRIDGE},
    'arm_driver': {s.name for s in ARM_DRIVER},
    'door_opener': {s.name for s in DOOR_OPENER},
    'robot.yaml': _robot_fields(),
}


def _references() -> list[tuple[str, str]]:
    return REFERENCE.findall(PAGE.read_text())


def test_the_page_names_parameters_of_every_part():
    found = {owner for owner, _ in _references()}
    assert found == set(DECLARED), found
    assert len(set(_references())) >= 30


@pytest.mark.parametrize('owner,name', sorted(set(_references())))
def test_each_named_parameter_is_declared_by_its_node(owner, name):
    assert name in DECLARED[owner], f'`{owner}:{name}` is not declared by {owner}'


def test_the_can_commands_use_the_drivers_bit_rate():
    bitrate = yaml.safe_load((CONFIG / 'hardware.yaml').read_text())['arm_driver'][
        'ros__parameters']['can_bitrate']
    text = PAGE.read_text()
    quoted = [int(b) for b in re.findall(r'(?:bitrate |BitRate=)(\d+)', text)]
    slcand = {int(s) for s in re.findall(r'slcand [^\n]*-s(\d)', text)}
    assert len(quoted) >= 2 and set(quoted) == {bitrate}, quoted
    # slcand's -s codes: 0..8 = 10k, 20k, 50k, 100k, 125k, 250k, 500k, 800k, 1M
    codes = [10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 800_000, 1_000_000]
    assert slcand and {codes[s] for s in slcand} == {bitrate}, slcand
