"""Where the emulators find the arm driver's wiring: the node's own params files, by section."""

import pytest
import yaml

from atrv_common.config_files import config_file
from atrv_sim.arm_wiring import driver_params_file, load_arm_wiring, params_files_in_args


def _params(path, **sections):
    path.write_text(yaml.safe_dump({k: {'ros__parameters': v} for k, v in sections.items()}))
    return str(path)


def test_params_files_are_taken_from_the_ros_args_only():
    argv = ['sim_world', '--params-file', 'not_ros.yaml', '--ros-args', '--params-file', 'a.yaml',
            '-p', 'x:=1', '--', '--params-file', 'after.yaml', '--ros-args', '--params-file',
            'b.yaml']
    assert params_files_in_args(argv) == ['a.yaml', 'b.yaml']


def test_the_last_own_params_file_with_the_section_wins(tmp_path):
    sim = yaml.safe_load(config_file('sim.yaml').read_text())
    first = _params(tmp_path / 'first.yaml', arm_driver=sim['arm_driver']['ros__parameters'])
    other = _params(tmp_path / 'other.yaml', sim_world={})
    moved_magnet = {**sim['arm_driver']['ros__parameters'], 'magnet_pin': 12}
    last = _params(tmp_path / 'last.yaml', arm_driver=moved_magnet)
    argv = ['x', '--ros-args', '--params-file', first, '--params-file', last,
            '--params-file', other]
    assert driver_params_file('', 'arm_driver', argv) == last
    assert load_arm_wiring(last).magnet_pin == 12
    assert driver_params_file(first, 'arm_driver', argv) == first
    assert driver_params_file('', 'arm_driver', ['x']) == str(config_file('sim.yaml'))


def test_per_joint_lists_must_match_the_joints(tmp_path):
    driver = yaml.safe_load(config_file('sim.yaml').read_text())['arm_driver']['ros__parameters']
    path = _params(tmp_path / 'p.yaml', arm_driver={**driver, 'module_ids': [13, 12]})
    with pytest.raises(ValueError, match='module_ids'):
        load_arm_wiring(path)
    path = _params(tmp_path / 'q.yaml', arm_driver={**driver, 'solenoid_pins': [8]})
    with pytest.raises(ValueError, match='solenoid_pins'):
        load_arm_wiring(path)
