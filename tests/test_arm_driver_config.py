"""config/sim.yaml and config/hardware.yaml sections of arm_driver / arm_emulator validate."""

import pytest
import yaml

from atrv_common.params import ParameterError, validate
from clutch_arm_driver.driver_config import PARAM_SPECS, build_config
from rosharness import CONFIG


def section(file, node):
    return yaml.safe_load((CONFIG / file).read_text())[node]['ros__parameters']


@pytest.mark.parametrize('file', ['sim.yaml', 'hardware.yaml'])
def test_arm_driver_sections_build(file):
    cfg = build_config(validate(PARAM_SPECS, section(file, 'arm_driver')))
    names = [j.name for j in cfg.controller.joints]
    assert names == ['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint']
    assert [j.module_id for j in cfg.controller.joints] == [13, 12, 11]
    assert [j.solenoid_pin for j in cfg.controller.joints] == [8, 9, None]
    assert [j.lock_sensor_pin for j in cfg.controller.joints] == [2, 3, None]
    assert cfg.controller.magnet_pin == 10 and not cfg.controller.encoder_sees_joint_when_free
    assert cfg.controller.grasp_sensor_pin == 4
    assert cfg.joint_state_rate_hz >= 100.0


def test_sim_and_hardware_differ_only_in_devices_and_timing():
    sim, hw = section('sim.yaml', 'arm_driver'), section('hardware.yaml', 'arm_driver')
    differ = {k for k in sim if sim[k] != hw.get(k)}
    assert differ <= {'autostart', 'can_interface', 'can_channel', 'slcan_sleep_after_open_s',
                      'reply_timeout_s', 'firmata_port'}, differ


def test_arm_emulator_section_validates():
    from atrv_sim.arm_emulator_main import PARAM_SPECS as EMULATOR_SPECS
    values = validate(EMULATOR_SPECS, section('sim.yaml', 'arm_emulator'))
    assert values['module_ids'] == [13, 12, 11] and values['can_bitrate'] == 500000


@pytest.mark.parametrize('override,name', [
    ({'module_ids': [13, 12]}, 'module_ids'),
    ({'solenoid_pins': [8, 2]}, 'solenoid_pins'),
    ({'clutched_joints': ['elbow', 'wrist_yaw_joint']}, 'clutched_joints'),
    ({'min_pos_rad': [1.0, -2.9, -2.0]}, None),
    ({'can_bitrate': 123}, 'can_bitrate'),
    ({'typo_param': 1}, 'typo_param'),
    ({'grasp_sensor_pin': 10}, 'grasp_sensor_pin'),
    ({'grasp_sensor_pin': -2}, 'grasp_sensor_pin'),
])
def test_bad_parameters_name_the_parameter(override, name):
    values = {**section('sim.yaml', 'arm_driver'), **override}
    if override.get('min_pos_rad'):
        values['max_pos_rad'] = [0.5, 2.9, 2.0]
        name = 'min_pos_rad'
    with pytest.raises(ParameterError) as err:
        build_config(validate(PARAM_SPECS, values))
    assert err.value.name == name


def test_no_grasp_sensor_is_minus_one():
    values = {**section('sim.yaml', 'arm_driver'), 'grasp_sensor_pin': -1}
    assert build_config(validate(PARAM_SPECS, values)).controller.grasp_sensor_pin is None
