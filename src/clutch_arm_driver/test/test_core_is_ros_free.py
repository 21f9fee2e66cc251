"""The core modules (codecs, transports, controller, config) never import rclpy."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / 'clutch_arm_driver'
CORE = ['powercube_codec', 'powercube_bus', 'firmata_codec', 'firmata_link', 'arm_controller',
        'driver_config']


@pytest.mark.parametrize('module', CORE)
def test_core_module_does_not_import_ros(module):
    tree = ast.parse((PKG / f'{module}.py').read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split('.')[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split('.')[0])
            if node.module.startswith('atrv_common.'):
                assert node.module in ('atrv_common.params', 'atrv_common.serial_link')
    assert not imported & {'rclpy', 'rcl_interfaces', 'sensor_msgs', 'std_msgs', 'atrv_sim'}
