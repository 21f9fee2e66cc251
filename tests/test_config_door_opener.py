"""The door_opener sections of both params files validate against the node's own specs."""

import pytest
import yaml

from atrv_common.params import ParameterError, validate
from door_opening_behavior.opener_params import PARAMS
from rosharness import CONFIG


@pytest.mark.parametrize('name', ['sim.yaml', 'hardware.yaml'])
def test_door_opener_section_validates(name):
    values = yaml.safe_load((CONFIG / name).read_text())['door_opener']['ros__parameters']
    checked = validate(PARAMS, values)
    assert checked['drive_speed_mps'] <= 1.0


def test_hardware_drive_away_stays_within_the_base_bridge_limits():
    cfg = yaml.safe_load((CONFIG / 'hardware.yaml').read_text())
    opener = cfg['door_opener']['ros__parameters']
    bridge = cfg['base_bridge']['ros__parameters']
    assert opener['drive_speed_mps'] <= bridge['max_speed_mps']
    assert opener['drive_accel_mps2'] <= bridge['max_accel_mps2']


def test_a_typo_in_the_section_is_named():
    values = {'drive_sped_mps': 0.5}
    with pytest.raises(ParameterError, match='drive_sped_mps'):
        validate(PARAMS, values)


@pytest.mark.parametrize('name', ['sim.yaml', 'hardware.yaml'])
def test_the_teleop_hold_door_opener_waits_out_is_the_bridges(name):
    """door_opener refuses a start for teleop_hold_s after teleop; shorter than the bridge's
    hold, a start would be accepted and then find autonomy still held out."""
    cfg = yaml.safe_load((CONFIG / name).read_text())
    opener = validate(PARAMS, cfg['door_opener']['ros__parameters'])
    assert opener['teleop_hold_s'] == cfg['base_bridge']['ros__parameters']['teleop_hold_s']
