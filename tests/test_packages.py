"""Every package is a real ament_python package that colcon, rosdep and `ros2 run` accept."""

import ast
import os
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

from rosharness import INSTALL, REPO_ROOT

PACKAGES = sorted(p.parent.name for p in (REPO_ROOT / 'src').glob('*/package.xml'))
EXPECTED = {'atrv_base_bridge', 'atrv_common', 'atrv_sim', 'clutch_arm_driver',
            'door_opening_behavior'}


def test_layout():
    assert set(PACKAGES) == EXPECTED
    assert (REPO_ROOT / 'ros2_ws' / 'src').resolve() == (REPO_ROOT / 'src').resolve()
    for path in ('config', 'tests', 'docker/Dockerfile', 'README.md', 'requirements.txt'):
        assert (REPO_ROOT / path).exists(), path


@pytest.mark.parametrize('name', PACKAGES)
def test_package_manifest(name):
    root = REPO_ROOT / 'src' / name
    pkg = parse_package(root / 'package.xml')
    pkg.validate()
    assert pkg.package_format == 3
    assert pkg.name == name
    assert pkg.get_build_type() == 'ament_python'
    assert (root / 'resource' / name).exists()
    assert f'script_dir=$base/lib/{name}' in (root / 'setup.cfg').read_text()
    declared = {d.name for d in pkg.exec_depends}
    assert 'rclpy' in declared


def _console_scripts(setup_py: Path) -> list[str]:
    tree = ast.parse(setup_py.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return [elt.value.split('=')[0].strip() for elt in value.elts]
    return []


@pytest.mark.parametrize('name', PACKAGES)
def test_executables_installed(name):
    for exe in _console_scripts(REPO_ROOT / 'src' / name / 'setup.py'):
        path = INSTALL / name / 'lib' / name / exe
        assert path.exists(), f'{path} missing: colcon build did not install {exe}'


@pytest.mark.parametrize('name', PACKAGES)
def test_exec_depends_cover_ros_imports(name):
    """Every ROS package a module imports is an exec_depend, so rosdep on the robot finds it."""
    root = REPO_ROOT / 'src' / name
    declared = {d.name for d in parse_package(root / 'package.xml').exec_depends}
    venv = Path(os.environ.get('VIRTUAL_ENV', REPO_ROOT / '.venv'))
    ros_packages = {p.name for p in (venv / 'share').glob('*_msgs')}
    ros_packages |= {'std_srvs', 'rclpy', 'rcl_interfaces', 'lifecycle_msgs'}
    ros_packages |= set(PACKAGES)
    imported = set()
    for py in (root / name).rglob('*.py'):
        for node in ast.walk(ast.parse(py.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split('.')[0])
    missing = {m for m in imported & ros_packages if m != name} - declared
    assert not missing, f'{name} imports {sorted(missing)} without an exec_depend'
