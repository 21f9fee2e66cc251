"""config/bringup.yaml through its one reader: what each variant runs, in which order, and what
the launch files and the demo are told to set."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from atrv_bringup.description import (
    BringupError,
    launch_entries,
    load_bringup,
    robot_description_xml,
    variant_names,
)

CONFIG = Path(__file__).resolve().parents[1] / 'config'
BRINGUP = CONFIG / 'bringup.yaml'
ROBOT_NODES = ['arm_driver', 'base_bridge', 'trial_recorder', 'door_opener', 'trial_watchdog',
               'robot_state_publisher']


def test_the_robot_runs_its_nodes_with_hardware_yaml_and_brings_the_drivers_up_arm_first():
    robot = load_bringup('robot', BRINGUP)
    assert robot.params_file == 'hardware.yaml'
    assert [n.name for n in robot.nodes] == ROBOT_NODES
    assert robot.lifecycle_nodes == ('arm_driver', 'base_bridge')
    assert not any(n.optional for n in robot.nodes)
    assert robot.all_nodes[-1].name == 'lifecycle_manager'
    assert robot.all_nodes[-1].package == 'atrv_bringup'


def test_the_simulation_adds_sim_world_first_and_runs_without_an_uninstalled_rsp():
    sim = load_bringup('sim', BRINGUP)
    assert sim.params_file == 'sim.yaml'
    assert [n.name for n in sim.nodes] == ['sim_world', *ROBOT_NODES]
    assert sim.lifecycle_nodes == load_bringup('robot', BRINGUP).lifecycle_nodes
    assert [n.name for n in sim.nodes if n.optional] == ['robot_state_publisher']
    here = sim.installed(lambda node: node.package != 'robot_state_publisher')
    assert [n.name for n in here.nodes] == ['sim_world', *ROBOT_NODES[:-1]]
    assert here.skipped == ('robot_state_publisher',)
    assert sim.installed(lambda node: True).nodes == sim.nodes


def test_the_manager_owns_the_lifecycle_nodes_transitions():
    sim = load_bringup('sim', BRINGUP)
    overrides = sim.overrides(manager_autostart=False)
    assert overrides == {'arm_driver': {'autostart': False},
                         'base_bridge': {'autostart': False},
                         'lifecycle_manager': {'node_names': ['arm_driver', 'base_bridge'],
                                               'autostart': False}}


def test_launch_entries_give_each_node_its_params_and_rsp_its_urdf(tmp_path):
    robot = load_bringup('robot', BRINGUP)
    entries = launch_entries(robot, '/cfg/hardware.yaml', True, lambda pkg: tmp_path / pkg)
    by_name = {e.name: e for e in entries}
    assert [e.name for e in entries] == [*ROBOT_NODES, 'lifecycle_manager']
    assert by_name['arm_driver'].params_files == ('/cfg/hardware.yaml',)
    assert by_name['arm_driver'].parameters == {'autostart': False}
    assert by_name['lifecycle_manager'].parameters == {
        'node_names': ['arm_driver', 'base_bridge'], 'autostart': True}
    rsp = by_name['robot_state_publisher']
    assert rsp.params_files == ()
    assert rsp.robot_description == tmp_path / 'atrv_description' / 'urdf' / 'atrv.urdf.xacro'
    assert by_name['door_opener'].robot_description is None


@pytest.mark.parametrize('variant', ['robot', 'sim'])
def test_each_variants_params_file_has_the_managers_section_for_that_variant(variant):
    bringup = load_bringup(variant, BRINGUP)
    sections = yaml.safe_load((CONFIG / bringup.params_file).read_text())
    manager = sections[bringup.manager.name]['ros__parameters']
    assert manager['bringup_variant'] == variant
    assert manager['autostart'] is False
    for name in bringup.lifecycle_nodes:     # the manager owns their transitions
        assert 'autostart' in sections[name]['ros__parameters']


def test_variant_names():
    assert variant_names(BRINGUP) == ('robot', 'sim')


def _write(tmp_path: Path, doc: dict) -> Path:
    path = tmp_path / 'bringup.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _doc(**node_fields) -> dict:
    return {'variants': {'robot': {'params_file': 'hardware.yaml'}},
            'nodes': [{'name': 'a', 'package': 'p', 'executable': 'a', 'lifecycle': True,
                       **node_fields}],
            'lifecycle_manager': {'name': 'm', 'package': 'p', 'executable': 'm'}}


@pytest.mark.parametrize('fields, error', [
    ({'lifecycyle': True}, r"nodes\[0\]: unknown field\(s\) lifecycyle"),
    ({'executable': ''}, r"nodes\[0\]: 'executable' must be a non-empty string"),
    ({'variants': ['moon']}, 'node a: variants names unknown variant'),
    ({'lifecycle': 'yes'}, 'lifecycle must be true or false'),
    ({'robot_description': 'atrv.urdf'}, "robot_description must be '<package>/<path>'"),
    ({'name': 'm'}, 'node name.* used twice: m'),
    ({'lifecycle': False}, 'no lifecycle node for the manager'),
])
def test_a_malformed_description_is_refused_naming_the_field(tmp_path, fields, error):
    with pytest.raises(BringupError, match=error):
        load_bringup('robot', _write(tmp_path, _doc(**fields)))


def test_an_unknown_variant_is_refused_listing_the_known_ones(tmp_path):
    with pytest.raises(BringupError, match="unknown bring-up variant 'sim'; known: robot"):
        load_bringup('sim', _write(tmp_path, _doc()))


def test_robot_description_xml_reads_a_urdf_and_expands_our_xacro(tmp_path):
    urdf = tmp_path / 'r.urdf'
    urdf.write_text('<robot name="atrv"/>')
    assert robot_description_xml(urdf) == '<robot name="atrv"/>'
    from atrv_common.config_files import config_file
    from atrv_description.urdf import xacro_file
    text = robot_description_xml(xacro_file(), config_file('sim.yaml'))
    for joint in ('base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint'):
        assert f'name="{joint}"' in text
