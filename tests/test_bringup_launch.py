"""The launch files, without ROS's launch: launch and launch_ros are not installable here, so
`ros2 launch atrv_bringup robot.launch.py` itself runs only on a ROS install.

What is checked here: the files compile; robot.launch.py and sim.launch.py include
bringup.launch.py with a variant bringup.yaml has; bringup.launch.py, run on stand-ins for the
launch API, makes one Node action per node of the description, in its order, with the
variant's installed params file, the manager last with the lifecycle nodes in order; and every
executable and params file the description names is in the colcon install space
(robot_state_publisher and the URDF package only on a ROS install: skipped where absent).
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from atrv_bringup.description import load_bringup, variant_names
from rosharness import INSTALL, REPO_ROOT

LAUNCH_SRC = REPO_ROOT / 'src' / 'atrv_bringup' / 'launch'
LAUNCH_SHARE = INSTALL / 'atrv_bringup' / 'share' / 'atrv_bringup' / 'launch'
CONFIG_SHARE = INSTALL / 'atrv_bringup' / 'share' / 'atrv_bringup' / 'config'
LAUNCH_FILES = ['bringup.launch.py', 'robot.launch.py', 'sim.launch.py']


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_file_compiles_and_is_installed(name):
    source = (LAUNCH_SRC / name).read_text()
    compile(source, name, 'exec')
    assert (LAUNCH_SHARE / name).resolve() == (LAUNCH_SRC / name).resolve()


class _Action:
    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class _Configuration:
    def __init__(self, name: str, default: str | None = None) -> None:
        self.name, self.default = name, default

    def perform(self, context: dict[str, str]) -> str:
        return context.get(self.name, self.default or '')


def _launch_api() -> dict[str, types.ModuleType]:
    """Stand-ins for the parts of launch / launch_ros the files use, recording their calls."""
    modules = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.substitutions', 'launch.launch_description_sources',
        'launch_ros', 'launch_ros.actions')}
    modules['launch'].LaunchDescription = lambda entities: list(entities)
    for name in ('DeclareLaunchArgument', 'LogInfo', 'OpaqueFunction',
                 'IncludeLaunchDescription'):
        setattr(modules['launch.actions'], name, type(name, (_Action,), {}))
    modules['launch.substitutions'].LaunchConfiguration = _Configuration
    modules['launch.launch_description_sources'].PythonLaunchDescriptionSource = \
        lambda path: path
    modules['launch_ros.actions'].Node = type('Node', (_Action,), {})
    return modules


@pytest.fixture
def launch_api(monkeypatch):
    for name, module in _launch_api().items():
        monkeypatch.setitem(sys.modules, name, module)


def _load(name: str) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(name.replace('.', '_'), LAUNCH_SHARE / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('name, variant', [('robot.launch.py', 'robot'),
                                           ('sim.launch.py', 'sim')])
def test_robot_and_sim_include_the_bringup_with_their_variant(launch_api, name, variant):
    assert variant in variant_names()
    entities = _load(name).generate_launch_description()
    include, = [e for e in entities if type(e).__name__ == 'IncludeLaunchDescription']
    assert Path(include.args[0]) == LAUNCH_SHARE / 'bringup.launch.py'
    arguments = dict(include.kwargs['launch_arguments'])
    assert arguments['variant'] == variant
    declared = {e.args[0] for e in entities if type(e).__name__ == 'DeclareLaunchArgument'}
    assert {a.name for a in arguments.values() if isinstance(a, _Configuration)} <= declared


def _bringup_nodes():
    module = _load('bringup.launch.py')
    entities = module.generate_launch_description()
    opaque, = [e for e in entities if type(e).__name__ == 'OpaqueFunction']
    return module, opaque.kwargs['function']


def test_sim_bringup_makes_the_descriptions_nodes_in_order(launch_api):
    _, nodes = _bringup_nodes()
    actions = nodes({'variant': 'sim', 'autostart': 'true'})
    sim = load_bringup('sim')
    skipped = [a.kwargs['msg'] for a in actions if type(a).__name__ == 'LogInfo']
    made = [a.kwargs for a in actions if type(a).__name__ == 'Node']
    expected = [n for n in sim.all_nodes if n.name != 'robot_state_publisher']
    assert skipped == ['robot_state_publisher: not installed, left out']
    assert [(m['package'], m['executable'], m['name']) for m in made] == [
        (n.package, n.executable, n.name) for n in expected]
    for m in made:
        assert Path(m['parameters'][0]) == CONFIG_SHARE / 'sim.yaml'
    by_name = {m['name']: m['parameters'][1] for m in made}
    assert by_name['lifecycle_manager'] == {'node_names': ['arm_driver', 'base_bridge'],
                                            'autostart': True}
    assert by_name['arm_driver'] == by_name['base_bridge'] == {'autostart': False}


def test_robot_bringup_gives_rsp_its_urdf_and_takes_a_params_file(launch_api, tmp_path):
    module, nodes = _bringup_nodes()
    share = {'atrv_description': tmp_path}
    (tmp_path / 'urdf').mkdir()
    (tmp_path / 'urdf' / 'atrv.urdf.xacro').write_text('<robot/>')
    module.get_package_share_directory = lambda pkg: share.get(pkg, tmp_path / pkg)
    module.robot_description_xml = \
        lambda path, params: f'<robot from="{path.name}" params="{params}"/>'
    actions = nodes({'variant': 'robot', 'params_file': '/home/atrv/door.yaml',
                     'autostart': 'false'})
    made = {a.kwargs['name']: a.kwargs for a in actions if type(a).__name__ == 'Node'}
    assert list(made) == [n.name for n in load_bringup('robot').all_nodes]
    assert made['door_opener']['parameters'][0] == '/home/atrv/door.yaml'
    assert made['robot_state_publisher']['parameters'] == [
        {}, {'robot_description':
             '<robot from="atrv.urdf.xacro" params="/home/atrv/door.yaml"/>'}]
    assert made['lifecycle_manager']['parameters'][1]['autostart'] is False


def _nodes_of_every_variant():
    return [(v, n) for v in variant_names() for n in load_bringup(v).all_nodes]


@pytest.mark.parametrize('variant, node', _nodes_of_every_variant(),
                         ids=lambda x: x if isinstance(x, str) else x.name)
def test_every_executable_the_description_names_is_installed(variant, node):
    path = INSTALL / node.package / 'lib' / node.package / node.executable
    if node.package == 'robot_state_publisher' and not path.exists():
        pytest.skip('robot_state_publisher is not installed here: exercised on a ROS install')
    assert path.is_file(), f'{variant}: {node.name}: {path} missing'


@pytest.mark.parametrize('variant', variant_names())
def test_every_params_file_the_description_names_is_installed(variant):
    assert (CONFIG_SHARE / load_bringup(variant).params_file).is_file()
