"""LifecycleSequence on fake nodes: the order of transitions, the roll-back of a half-done
start-up, the shutdown order and the messages that name the node and the transition."""

from __future__ import annotations

import pytest

from atrv_bringup.lifecycle_sequence import (
    ACTIVE,
    INACTIVE,
    PARAMS,
    UNCONFIGURED,
    LifecycleSequence,
    managed_nodes,
    parse_failure,
)
from atrv_common.params import ParameterError, validate

NEXT = {('unconfigured', 'configure'): INACTIVE, ('inactive', 'activate'): ACTIVE,
        ('active', 'deactivate'): INACTIVE, ('inactive', 'cleanup'): UNCONFIGURED}


class FakeNodes:
    """Lifecycle nodes that take the transitions their state allows, except the ones told to
    fail; every call is logged in order."""

    def __init__(self, *names: str, fail: tuple[str, str] | None = None,
                 states: dict[str, str] | None = None) -> None:
        self.states = {n: UNCONFIGURED for n in names} | (states or {})
        self.fail = fail
        self.calls: list[tuple[str, str]] = []

    def transition(self, node: str, transition: str) -> tuple[bool, str]:
        self.calls.append((node, transition))
        target = NEXT.get((self.states[node], transition))
        if target is None:
            return False, f'not allowed from {self.states[node]}'
        if (node, transition) == self.fail:
            return False, 'the node refused it'
        self.states[node] = target
        return True, ''

    def state(self, node: str) -> str:
        return self.states[node]


def test_startup_configures_all_in_order_then_activates_all_in_order():
    nodes = FakeNodes('arm_driver', 'base_bridge', 'gripper')
    outcome = LifecycleSequence(list(nodes.states), nodes.transition, nodes.state).startup()
    assert outcome.ok, outcome.message
    assert nodes.calls == [('arm_driver', 'configure'), ('base_bridge', 'configure'),
                           ('gripper', 'configure'), ('arm_driver', 'activate'),
                           ('base_bridge', 'activate'), ('gripper', 'activate')]
    assert set(nodes.states.values()) == {ACTIVE}
    assert outcome.message == 'active: arm_driver, base_bridge, gripper'


def test_a_configure_failure_cleans_up_what_was_configured_in_reverse_order():
    nodes = FakeNodes('a', 'b', 'c', fail=('c', 'configure'))
    outcome = LifecycleSequence(['a', 'b', 'c'], nodes.transition, nodes.state).startup()
    assert not outcome.ok
    assert (outcome.failed_node, outcome.failed_transition) == ('c', 'configure')
    assert nodes.calls == [('a', 'configure'), ('b', 'configure'), ('c', 'configure'),
                           ('b', 'cleanup'), ('a', 'cleanup')]
    assert set(nodes.states.values()) == {UNCONFIGURED}
    assert outcome.message.startswith('c: configure failed: the node refused it')
    assert 'rolled back: b cleanup, a cleanup' in outcome.message
    assert parse_failure(outcome.message) == ('c', 'configure')


def test_an_activate_failure_deactivates_then_cleans_up_in_reverse_order():
    nodes = FakeNodes('a', 'b', 'c', fail=('b', 'activate'))
    outcome = LifecycleSequence(['a', 'b', 'c'], nodes.transition, nodes.state).startup()
    assert not outcome.ok
    assert (outcome.failed_node, outcome.failed_transition) == ('b', 'activate')
    assert nodes.calls[:5] == [('a', 'configure'), ('b', 'configure'), ('c', 'configure'),
                               ('a', 'activate'), ('b', 'activate')]
    assert nodes.calls[5:] == [('a', 'deactivate'), ('c', 'cleanup'), ('b', 'cleanup'),
                               ('a', 'cleanup')]
    assert ACTIVE not in nodes.states.values()
    assert set(nodes.states.values()) == {UNCONFIGURED}
    assert outcome.message.startswith('b: activate failed: ')
    assert parse_failure(outcome.message) == ('b', 'activate')


def test_a_failing_roll_back_is_reported_and_the_rest_is_still_undone():
    nodes = FakeNodes('a', 'b', 'c', fail=('c', 'activate'))
    original = nodes.transition

    def transition(node, name):
        if (node, name) == ('b', 'deactivate'):
            nodes.calls.append((node, name))
            return False, 'halt timed out'
        return original(node, name)
    outcome = LifecycleSequence(['a', 'b', 'c'], transition, nodes.state).startup()
    assert not outcome.ok and outcome.failed_node == 'c'
    assert ('a', 'deactivate') in nodes.calls   # after b's failed deactivate
    assert 'roll-back incomplete: b: deactivate failed: halt timed out' in outcome.message
    assert nodes.states['a'] == UNCONFIGURED


def test_nodes_already_up_are_left_alone_and_not_rolled_back():
    """A node that autostarted is not configured twice; a failure after it does not undo a
    state this start-up did not make."""
    nodes = FakeNodes('a', 'b', states={'a': ACTIVE}, fail=('b', 'configure'))
    outcome = LifecycleSequence(['a', 'b'], nodes.transition, nodes.state).startup()
    assert not outcome.ok
    assert nodes.calls == [('b', 'configure')]
    assert nodes.states['a'] == ACTIVE


def test_a_node_in_an_unexpected_state_fails_startup_naming_it():
    nodes = FakeNodes('a', 'b', states={'b': 'finalized'})
    outcome = LifecycleSequence(['a', 'b'], nodes.transition, nodes.state).startup()
    assert not outcome.ok
    assert outcome.message.startswith('b: configure failed: it is finalized, not unconfigured')
    assert nodes.calls == [('a', 'configure'), ('a', 'cleanup')]


def test_no_answer_to_get_state_fails_naming_the_node():
    nodes = FakeNodes('a', 'b')
    outcome = LifecycleSequence(['a', 'b'], nodes.transition,
                                lambda n: None if n == 'b' else nodes.state(n)).startup()
    assert not outcome.ok
    assert outcome.message.startswith('b: configure failed: get_state did not answer')


def test_shutdown_deactivates_all_then_cleans_up_all_in_reverse_order():
    nodes = FakeNodes('a', 'b', 'c')
    sequence = LifecycleSequence(['a', 'b', 'c'], nodes.transition, nodes.state)
    assert sequence.startup().ok
    nodes.calls.clear()
    outcome = sequence.shutdown()
    assert outcome.ok, outcome.message
    assert nodes.calls == [('c', 'deactivate'), ('b', 'deactivate'), ('a', 'deactivate'),
                           ('c', 'cleanup'), ('b', 'cleanup'), ('a', 'cleanup')]
    assert set(nodes.states.values()) == {UNCONFIGURED}


def test_shutdown_goes_on_past_a_failure_and_names_the_first():
    nodes = FakeNodes('a', 'b', 'c', states={n: ACTIVE for n in 'abc'}, fail=('b', 'deactivate'))
    outcome = LifecycleSequence(['a', 'b', 'c'], nodes.transition, nodes.state).shutdown()
    assert not outcome.ok
    assert (outcome.failed_node, outcome.failed_transition) == ('b', 'deactivate')
    assert nodes.states == {'a': UNCONFIGURED, 'b': ACTIVE, 'c': UNCONFIGURED}
    assert outcome.message.startswith('b: deactivate failed: the node refused it')


def test_without_a_state_query_the_sequence_tracks_states_itself():
    nodes = FakeNodes('a', 'b', fail=('b', 'activate'))
    sequence = LifecycleSequence(['a', 'b'], nodes.transition)
    outcome = sequence.startup()
    assert not outcome.ok and outcome.failed_node == 'b'
    assert nodes.calls[-3:] == [('a', 'deactivate'), ('b', 'cleanup'), ('a', 'cleanup')]
    assert sequence.states == {'a': UNCONFIGURED, 'b': UNCONFIGURED}


def test_every_transition_is_logged_with_the_node():
    lines: list[tuple[str, str]] = []
    nodes = FakeNodes('a', 'b', fail=('b', 'configure'))
    LifecycleSequence(['a', 'b'], nodes.transition, nodes.state,
                      log=lambda level, text: lines.append((level, text))).startup()
    assert ('info', 'a: configure ...') in lines
    assert ('info', 'a: configure ok, inactive') in lines
    assert ('error', 'b: configure failed: the node refused it') in lines
    assert ('info', 'a: cleanup ok, unconfigured') in lines


@pytest.mark.parametrize('names', [[], ['a', 'a']])
def test_an_empty_or_doubled_node_list_is_refused(names):
    with pytest.raises(ValueError):
        LifecycleSequence(names, lambda n, t: (True, ''))


def test_parse_failure_reads_only_failure_texts():
    assert parse_failure('arm_driver: activate failed: homing timed out') == (
        'arm_driver', 'activate')
    assert parse_failure('active: arm_driver, base_bridge') is None
    assert parse_failure('/lifecycle_manager/startup did not answer within 60 s') is None


def test_node_names_come_from_the_parameter_or_the_bringup_variant():
    explicit = validate(PARAMS, {'node_names': ['x', 'y']})
    assert managed_nodes(explicit) == ['x', 'y']
    from_variant = validate(PARAMS, {'bringup_variant': 'robot'})
    assert managed_nodes(from_variant) == ['arm_driver', 'base_bridge']
    with pytest.raises(ParameterError, match='node_names'):
        managed_nodes(validate(PARAMS, {}))
    with pytest.raises(ParameterError, match="bringup_variant.*unknown bring-up variant 'moon'"):
        managed_nodes(validate(PARAMS, {'bringup_variant': 'moon'}))
    with pytest.raises(ParameterError, match='twice'):
        managed_nodes(validate(PARAMS, {'node_names': ['x', 'x']}))
