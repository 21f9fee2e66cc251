"""The packages as colcon, rosdep and `ros2 run` see them, checked from the sources.

- every package is a valid ament_python package whose executables colcon installed;
- every package.xml declares exactly what its code and launch files import or start, and the
  packages of the bring-up variant it brings up (a missing dependency breaks rosdep on the
  robot, a surplus one drags tooling onto it);
- the ROS-free cores import no ROS client library, transitively;
- the robot runtime imports without the offline tooling (matplotlib, mcap, the simulator).

docs/architecture.md lists the same dependencies; a test compares the two.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

from rosharness import INSTALL, REPO_ROOT

SRC = REPO_ROOT / 'src'
PACKAGES = sorted(p.parent.name for p in SRC.glob('*/package.xml'))
EXPECTED = {'atrv_base_bridge', 'atrv_bringup', 'atrv_common', 'atrv_description', 'atrv_recorder',
            'atrv_sim', 'atrv_testing', 'atrv_trials', 'clutch_arm_driver',
            'door_opening_behavior'}

# Python modules that are not ROS packages, by their rosdep key.
PYTHON_KEYS = {
    'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'serial': 'python3-serial',
    'can': 'python3-can', 'mujoco': 'python3-mujoco', 'matplotlib': 'python3-matplotlib',
    'mcap': 'python3-mcap', 'mcap_ros2': 'python3-mcap-ros2-support',
    'pytest': 'python3-pytest', 'hypothesis': 'python3-hypothesis',
    'rosbags': 'python3-rosbags', 'catkin_pkg': 'python3-catkin-pkg',
    'xacro': 'xacro', 'urdf_parser_py': 'urdfdom_py', 'PIL': 'python3-pil',
}
ROS_MODULES = {'rclpy', 'rcl_interfaces', 'lifecycle_msgs', 'std_srvs', 'ament_index_python',
               'launch', 'launch_ros'}

# Modules that map ROS onto a core: the only ones allowed to import rclpy or message types.
ROS_FACING = {
    'atrv_common': {'node_main', 'ros_params', 'diagnostics'},
    'atrv_base_bridge': {'node'},
    'clutch_arm_driver': {'node'},
    'door_opening_behavior': {'door_opener_node'},
    'atrv_recorder': {'recorder_node'},
    'atrv_sim': {'node', 'rflex_emulator_main', 'arm_emulator_main'},
    'atrv_trials': {'spun_node', 'trial_runner', 'cli_trials', 'cli'},
    'atrv_testing': set(),
    'atrv_bringup': {'lifecycle_manager_node', 'trial_watchdog_node'},
    'atrv_description': set(),
}
# The robot runs these; none of them may need the offline tooling or the simulator.
RUNTIME = ('atrv_common', 'atrv_base_bridge', 'clutch_arm_driver', 'door_opening_behavior',
           'atrv_bringup', 'atrv_description')
# The variant of config/bringup.yaml each package brings up: the packages of its nodes (the
# optional ones excepted) are that package's run-time dependencies. sim.launch.py serves a
# development workspace, where the simulator is built with atrv_trials: the robot's bring-up
# package does not depend on it.
BROUGHT_UP = {'atrv_bringup': 'robot', 'atrv_trials': 'sim'}
OFFLINE = ('matplotlib', 'mcap', 'mcap_ros2', 'mujoco', 'atrv_sim', 'atrv_trials',
           'atrv_testing', 'rosbags', 'PIL')


def _ros_message_packages() -> set[str]:
    import rclpy  # noqa: F401  (the venv's ament prefix holds the message packages)
    prefix = Path(sys.prefix)
    return {p.name for p in (prefix / 'share').glob('*_msgs')} | {'std_srvs'}


def _imports(paths) -> set[str]:
    found: set[str] = set()
    for py in paths:
        for node in ast.walk(ast.parse(py.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module.split('.')[0])
    return found


def _started(paths) -> set[str]:
    """Packages whose executables the code starts: `group.start('pkg', 'exe')`,
    `Part(label, 'pkg', 'exe', ...)`."""
    found: set[str] = set()
    for py in paths:
        for node in ast.walk(ast.parse(py.read_text())):
            if not isinstance(node, ast.Call):
                continue
            name = node.func.attr if isinstance(node.func, ast.Attribute) else \
                getattr(node.func, 'id', '')
            index = {'start': 0, 'Part': 1}.get(name)
            if index is None or len(node.args) <= index:
                continue
            arg = node.args[index]
            if isinstance(arg, ast.Constant) and arg.value in EXPECTED:
                found.add(arg.value)
    return found


def _brought_up(name: str) -> set[str]:
    """Packages of the nodes the package's bring-up variant starts, optional ones excepted."""
    from atrv_bringup.description import load_bringup

    if name not in BROUGHT_UP:
        return set()
    bringup = load_bringup(BROUGHT_UP[name], SRC / 'atrv_bringup' / 'config' / 'bringup.yaml')
    return {n.package for n in bringup.all_nodes if not n.optional}


def _keys(modules: set[str], ros: set[str]) -> set[str]:
    keys = set()
    for m in modules:
        if m in PYTHON_KEYS:
            keys.add(PYTHON_KEYS[m])
        elif m in ros or m in EXPECTED:
            keys.add(m)
    return keys


def _code(name: str) -> list[Path]:
    """The package's Python modules (importable here; the launch files are not)."""
    return sorted((SRC / name / name).rglob('*.py'))


def _launch_files(name: str) -> list[Path]:
    return sorted((SRC / name / 'launch').glob('*.py'))


def _tests(name: str) -> list[Path]:
    return sorted((SRC / name / 'test').rglob('*.py'))


def test_layout():
    assert set(PACKAGES) == EXPECTED
    assert (REPO_ROOT / 'ros2_ws' / 'src').resolve() == SRC.resolve()
    assert (REPO_ROOT / 'config').resolve() == (SRC / 'atrv_bringup' / 'config').resolve()
    for path in ('tests', 'docker/Dockerfile', 'README.md', 'requirements.txt',
                 'docs/architecture.md'):
        assert (REPO_ROOT / path).exists(), path


@pytest.mark.parametrize('name', PACKAGES)
def test_package_manifest(name):
    root = SRC / name
    pkg = parse_package(root / 'package.xml')
    pkg.validate()
    assert pkg.package_format == 3
    assert pkg.name == name
    assert pkg.get_build_type() == 'ament_python'
    assert (root / 'resource' / name).exists()
    assert f'script_dir=$base/lib/{name}' in (root / 'setup.cfg').read_text()


@pytest.mark.parametrize('name', PACKAGES)
def test_package_xml_declares_exactly_what_the_code_imports_or_starts(name):
    pkg = parse_package(SRC / name / 'package.xml')
    ros = _ros_message_packages() | ROS_MODULES
    code = _code(name) + _launch_files(name)
    runtime = (_keys(_imports(code) | _started(code), ros) | _brought_up(name)) - {name}
    tested = _keys(_imports(_tests(name)) | _started(_tests(name)), ros) - {name} - runtime
    exec_depends = {d.name for d in pkg.exec_depends}
    test_depends = {d.name for d in pkg.test_depends}
    assert exec_depends == runtime, (
        f'{name}: exec_depend missing {sorted(runtime - exec_depends)}, '
        f'surplus {sorted(exec_depends - runtime)}')
    assert test_depends == tested, (
        f'{name}: test_depend missing {sorted(tested - test_depends)}, '
        f'surplus {sorted(test_depends - tested)}')


@pytest.mark.parametrize('name', [p for p in PACKAGES if (SRC / p / 'test').is_dir()])
def test_package_tests_need_nothing_from_the_tests_folder(name):
    """A package's tests run on their own (pytest in the package, colcon test): they import no
    module of tests/, and no root conftest.py or `pythonpath = tests` hands them one."""
    harness = {p.stem for p in (REPO_ROOT / 'tests').glob('*.py')}
    used = _imports(_tests(name)) & harness
    assert not used, f'{name} tests import {sorted(used)} from tests/'
    assert not (REPO_ROOT / 'conftest.py').exists(), 'a root conftest.py loads for every test'
    assert 'pythonpath' not in (REPO_ROOT / 'pytest.ini').read_text()


def test_the_dependency_test_counts_launch_files_and_the_brought_up_variant():
    assert 'launch_ros' in _imports(_launch_files('atrv_bringup'))
    assert {'robot_state_publisher', 'clutch_arm_driver'} <= _brought_up('atrv_bringup')
    assert 'atrv_sim' not in _brought_up('atrv_bringup')
    assert 'atrv_sim' in _brought_up('atrv_trials')


def test_the_dependency_test_sees_a_missing_and_a_started_package(tmp_path):
    """The scanner itself: an import and a started executable both count."""
    (tmp_path / 'm.py').write_text(
        'import numpy\nfrom std_msgs.msg import Bool\n'
        "def f(g):\n    g.start('atrv_sim', 'sim_world')\n"
        "    Part('x', 'atrv_recorder', 'trial_recorder', '/x')\n")
    files = [tmp_path / 'm.py']
    assert _keys(_imports(files) | _started(files), {'std_msgs'}) == {
        'python3-numpy', 'std_msgs', 'atrv_sim', 'atrv_recorder'}


@pytest.mark.parametrize('name', PACKAGES)
def test_setup_py_installs_what_the_package_xml_names(name):
    text = (SRC / name / 'setup.py').read_text()
    assert f"package_name = '{name}'" in text
    pkg = parse_package(SRC / name / 'package.xml')
    assert f"description='{pkg.description}'" in text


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
    for exe in _console_scripts(SRC / name / 'setup.py'):
        path = INSTALL / name / 'lib' / name / exe
        assert path.exists(), f'{path} missing: colcon build did not install {exe}'


def test_bringup_installs_every_params_file():
    share = INSTALL / 'atrv_bringup' / 'share' / 'atrv_bringup' / 'config'
    names = sorted(p.name for p in (SRC / 'atrv_bringup' / 'config').glob('*.yaml'))
    assert names == ['bringup.yaml', 'doors.yaml', 'hardware.yaml', 'robot.yaml', 'sim.yaml']
    for n in names:
        assert (share / n).is_file(), share / n


_BLOCKER = """
import importlib, importlib.abc, pkgutil, sys
BLOCKED = set({blocked!r})
class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path, target=None):
        if fullname.split('.')[0] in BLOCKED:
            raise ImportError(f'blocked: {{fullname}}')
        return None
sys.meta_path.insert(0, Blocker())
failed = []
for module in {modules!r}:
    try:
        importlib.import_module(module)
    except ImportError as exc:
        failed.append(f'{{module}}: {{exc}}')
print('\\n'.join(failed))
sys.exit(1 if failed else 0)
"""


def _import_blocking(modules: list[str], blocked: set[str]) -> subprocess.CompletedProcess:
    code = _BLOCKER.format(blocked=sorted(blocked), modules=modules)
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize('name', sorted(ROS_FACING))
def test_ros_free_cores_import_without_rclpy(name):
    """Every module but the package's ROS-facing ones imports with rclpy and the message
    packages unavailable (so the check is transitive, not a grep)."""
    modules = [f'{name}.{p.stem}' for p in _code(name)
               if p.stem not in ROS_FACING[name] and p.stem != '__init__']
    assert modules, name
    blocked = {'rclpy', 'rcl_interfaces', 'lifecycle_msgs', 'std_srvs', 'std_msgs',
               'sensor_msgs', 'geometry_msgs', 'nav_msgs', 'diagnostic_msgs', 'trajectory_msgs',
               'visualization_msgs'}
    result = _import_blocking(modules, blocked)
    assert result.returncode == 0, result.stdout + result.stderr


def test_ros_free_check_fails_on_a_module_that_needs_rclpy():
    result = _import_blocking(['atrv_common.node_main'], {'rclpy'})
    assert result.returncode == 1 and 'blocked: rclpy' in result.stdout


def test_runtime_packages_import_without_the_offline_tooling():
    modules = [f'{name}.{p.stem}' for name in RUNTIME for p in _code(name)
               if p.stem != '__init__']
    result = _import_blocking(modules, set(OFFLINE))
    assert result.returncode == 0, result.stdout + result.stderr


def test_architecture_document_lists_the_package_xml_dependencies():
    """docs/architecture.md has a line `- **pkg**: dep, dep` per package in its dependency
    list; it must match the package.xml files (run-time dependencies on our own packages)."""
    text = (REPO_ROOT / 'docs' / 'architecture.md').read_text()
    listed = {m.group(1): {d.strip() for d in m.group(2).split(',') if d.strip() != '-'}
              for m in re.finditer(r'^- \*\*(\w+)\*\*: (.*)$', text, flags=re.M)}
    actual = {name: {d.name for d in parse_package(SRC / name / 'package.xml').exec_depends
                     if d.name in EXPECTED} for name in PACKAGES}
    assert listed == actual


ROBOT_IMAGE = {'atrv_common', 'atrv_base_bridge', 'clutch_arm_driver', 'door_opening_behavior',
               'atrv_recorder', 'atrv_bringup', 'atrv_description'}


def test_robot_image_builds_the_robot_packages_and_their_dependencies_only():
    text = (REPO_ROOT / 'docker' / 'Dockerfile').read_text()
    listed = set(re.search(r'^ARG ROBOT_PACKAGES="([^"]*)"', text, flags=re.M).group(1).split())
    assert listed == ROBOT_IMAGE
    for name in sorted(ROBOT_IMAGE):
        ours = {d.name for d in parse_package(SRC / name / 'package.xml').exec_depends
                if d.name in EXPECTED}
        assert ours <= ROBOT_IMAGE, f'{name} needs {sorted(ours - ROBOT_IMAGE)} on the robot'
