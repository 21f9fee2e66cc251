"""docs/foxglove-layout.json against what a trial bag and its replay copy hold: the panels the
README promises, on topics the recorder records (or the replay adds), and the plot's index
into /sim/ground_truth on the door's hinge."""

from __future__ import annotations

import json

import yaml

from atrv_recorder.recorder_node import DEFAULT_TOPICS
from atrv_sim.world import BASE_JOINTS
from rosharness import CONFIG, REPO_ROOT

LAYOUT = json.loads((REPO_ROOT / 'docs' / 'foxglove-layout.json').read_text())
REPLAY_TOPICS = {'/tf', '/tf_static'}


def _panel(kind: str) -> dict:
    (config,) = [c for key, c in LAYOUT['configById'].items() if key.split('!')[0] == kind]
    return config


def _topic(path: str) -> str:
    return '/' + path.lstrip('/').split('.')[0]


def test_the_layout_has_the_3d_scene_the_angle_plot_and_the_phases():
    three_d = _panel('3D')
    assert three_d['followTf'] == 'odom'
    visible = {t for t, c in three_d['topics'].items() if c.get('visible')}
    assert visible == {'/robot_description', '/door_opening/scene'}
    plot = [p['value'] for p in _panel('Plot')['paths']]
    assert [_topic(p) for p in plot] == ['/door_opening/door_angle', '/sim/ground_truth']
    assert [_topic(p['value']) for p in _panel('StateTransitions')['paths']] == [
        '/door_opening/phase']
    for panel in ('Plot', 'StateTransitions'):
        for path in _panel(panel)['paths']:
            assert _topic(path['value']) in set(DEFAULT_TOPICS) | REPLAY_TOPICS, path
    panels = set(LAYOUT['configById'])

    def leaves(node) -> set[str]:
        return {node} if isinstance(node, str) else leaves(node['first']) | leaves(
            node['second'])
    assert leaves(LAYOUT['layout']) == panels


def test_the_plots_ground_truth_index_is_the_door_hinge():
    """sim_world's /sim/ground_truth names: the base's three, the driver's joints, the object's."""
    sim = yaml.safe_load((CONFIG / 'sim.yaml').read_text())
    names = [*BASE_JOINTS, *sim['arm_driver']['ros__parameters']['joint_names'], 'door_hinge']
    (path,) = [p['value'] for p in _panel('Plot')['paths'] if 'ground_truth' in p['value']]
    index = int(path.split('position[')[1].split(']')[0])
    assert names[index] == 'door_hinge'
