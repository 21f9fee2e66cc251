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
    values = section(file, 'arm_driver')
    cfg = build_config(validate(PARAM_SPECS, values))
    joints = cfg.controller.joints
    assert [j.name for j in joints] == values['joint_names']
    assert [j.module_id for j in joints] == values['module_ids']
    clutched = [j for j in joints if j.name in values['clutched_joints']]
    assert [j.solenoid_pin for j in clutched] == values['solenoid_pins']
    assert [j.lock_sensor_pin for j in clutched] == values['lock_sensor_pins']
    assert all(j.solenoid_pin is None for j in joints if j not in clutched)
    assert cfg.controller.magnet_pin == values['magnet_pin']
    assert cfg.controller.grasp_sensor_pin == values['grasp_sensor_pin']
    assert not cfg.controller.encoder_sees_joint_when_free
    assert cfg.joint_state_rate_hz >= 100.0


def test_sim_and_hardware_differ_only_in_devices_and_timing():
    sim, hw = section('sim.yaml', 'arm_driver'), section('hardware.yaml', 'arm_driver')
    differ = {k for k in sim if sim[k] != hw.get(k)}
    assert differ <= {'autostart', 'can_interface', 'can_channel', 'slcan_sleep_after_open_s',
                      'reply_timeout_s', 'firmata_port', 'watchdog_period_s'}, differ


def test_the_emulators_are_wired_from_the_drivers_section():
    from atrv_sim.arm_emulator_main import PARAM_SPECS as EMULATOR_SPECS
    from atrv_sim.arm_wiring import load_arm_wiring, wiring_from_params
    from atrv_sim.sim_rig import PARAM_SPECS as WORLD_SPECS

    driver = build_config(validate(PARAM_SPECS, section('sim.yaml', 'arm_driver'))).controller
    wiring = load_arm_wiring(CONFIG / 'sim.yaml')
    assert wiring.module_ids == tuple(j.module_id for j in driver.joints)
    board = wiring.firmata_config()
    assert board.solenoid_pins == tuple((j.name, j.solenoid_pin) for j in driver.joints
                                        if j.solenoid_pin is not None)
    assert board.lock_sensor_pins == tuple((j.name, j.lock_sensor_pin) for j in driver.joints
                                           if j.lock_sensor_pin is not None)
    assert (board.magnet_pin, board.grasp_sensor_pin) == (driver.magnet_pin,
                                                          driver.grasp_sensor_pin)
    argv = ['arm_emulator', '--ros-args', '--params-file', str(CONFIG / 'sim.yaml')]
    for specs, node in ((EMULATOR_SPECS, 'arm_emulator'), (WORLD_SPECS, 'sim_world')):
        values = validate(specs, section('sim.yaml', node))
        assert wiring_from_params(values, argv) == wiring
        assert not {'module_ids', 'solenoid_pins', 'magnet_pin'} & set(section('sim.yaml', node))


def test_a_bad_or_incomplete_wiring_file_names_the_parameter(tmp_path):
    from atrv_sim.arm_emulator_main import PARAM_SPECS as EMULATOR_SPECS
    from atrv_sim.arm_wiring import wiring_from_params

    values = validate(EMULATOR_SPECS, section('sim.yaml', 'arm_emulator'))
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ParameterError) as err:
        wiring_from_params({**values, 'driver_params_file': str(missing)}, [])
    assert err.value.name == 'driver_params_file'
    partial = tmp_path / 'partial.yaml'
    driver = {k: v for k, v in section('sim.yaml', 'arm_driver').items() if k != 'magnet_pin'}
    partial.write_text(yaml.safe_dump({'arm_driver': {'ros__parameters': driver}}))
    with pytest.raises(ParameterError, match='arm_driver.magnet_pin'):
        wiring_from_params({**values, 'driver_params_file': str(partial)}, [])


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
