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


def _sim_section() -> dict:
    return yaml.safe_load((CONFIG / 'sim.yaml').read_text())['door_opener']['ros__parameters']


def test_a_command_line_bool_or_number_is_taken_as_text_by_a_string_parameter():
    """`-p course_correction:=true` and `-p theta3_0:=0.5` reach the node typed as a bool and a
    double; the string parameters take them as written, and a word outside the choices is
    named."""
    checked = validate(PARAMS, {'course_correction': True, 'theta3_0': 0.5, 'gamma': 1})
    assert (checked['course_correction'], checked['theta3_0'], checked['gamma']) == \
        ('true', '0.5', '1')
    with pytest.raises(ParameterError, match="course_correction.*'maybe' is not one of"):
        validate(PARAMS, {'course_correction': 'maybe'})


@pytest.mark.parametrize('value,profile_on,expected', [
    ('auto', True, None), ('auto', False, False), ('false', True, False),
    ('true', False, True)])
def test_course_correction_auto_is_per_pose_where_the_profile_allows_it(
        value, profile_on, expected):
    """None: the planner course-corrects the poses where that helps (test_sequencer_estimator);
    a profile that does not allow it drives straight, and a word overrides both."""
    from door_opening_behavior.door_opener_node import build_config

    p = validate(PARAMS, {**_sim_section(), 'course_correction': value})
    assert build_config(p, profile_on).course_correction is expected


def test_the_simulator_takes_each_profiles_choice_and_the_robot_drives_straight():
    hardware = yaml.safe_load((CONFIG / 'hardware.yaml').read_text())
    assert validate(PARAMS, _sim_section())['course_correction'] == 'auto'
    assert validate(PARAMS, hardware['door_opener']['ros__parameters'])[
        'course_correction'] == 'false'
