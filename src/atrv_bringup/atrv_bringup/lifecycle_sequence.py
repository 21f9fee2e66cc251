"""Bring lifecycle nodes up and down in order, and undo a half-done start-up (ROS-free).

The semantics of nav2's lifecycle_manager: startup configures every node in order, then
activates every node in order; if a transition fails, what this start-up activated is
deactivated and what it configured is cleaned up, both in reverse order, and the outcome names
the node and the transition that failed. shutdown deactivates, then cleans up, in reverse order.

The transitions themselves are a callable `transition(node, transition) -> (ok, message)` (the
node file maps it onto lifecycle_msgs/ChangeState); `state(node)`, when given, is asked before
each step so a node that is already inactive or active is not sent a transition it cannot take.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from atrv_common.params import ParamSpec

CONFIGURE, ACTIVATE, DEACTIVATE, CLEANUP = 'configure', 'activate', 'deactivate', 'cleanup'
UNCONFIGURED, INACTIVE, ACTIVE = 'unconfigured', 'inactive', 'active'
TRANSITIONS = (CONFIGURE, ACTIVATE, DEACTIVATE, CLEANUP)
# the primary state each transition ends in when it succeeds
TARGET_STATE = {CONFIGURE: INACTIVE, ACTIVATE: ACTIVE, DEACTIVATE: INACTIVE,
                CLEANUP: UNCONFIGURED}

PARAMS = [
    ParamSpec('node_names', 'string_array', [],
              'lifecycle nodes to manage, in configure/activate order ([] = the lifecycle '
              'nodes of bringup_variant)'),
    ParamSpec('bringup_variant', 'string', '',
              'variant of bringup.yaml whose lifecycle nodes to manage when node_names is []'),
    ParamSpec('bringup_file', 'string', '', "bringup.yaml to read ('' = atrv_bringup's "
                                            'installed copy)'),
    ParamSpec('autostart', 'bool', False, 'run startup once the node is up'),
    ParamSpec('service_timeout_s', 'double', 10.0,
              "how long to wait for a node's lifecycle services to appear", min=0.1, max=600.0),
    ParamSpec('transition_timeout_s', 'double', 30.0,
              'how long one transition may take (the arm homes in activate)', min=0.1,
              max=600.0),
    ParamSpec('diagnostics_period_s', 'double', 1.0, 'period of /diagnostics', min=0.05,
              max=60.0),
]

Transition = Callable[[str, str], tuple[bool, str]]
StateQuery = Callable[[str], 'str | None']
Log = Callable[[str, str], None]     # (level 'info' | 'error', text)


@dataclass(frozen=True)
class Outcome:
    ok: bool
    message: str
    failed_node: str = ''
    failed_transition: str = ''


def failure_text(node: str, transition: str, reason: str) -> str:
    """How every failed step reads: the node, then the transition."""
    return f'{node}: {transition} failed: {reason}'


def parse_failure(message: str) -> tuple[str, str] | None:
    """(node, transition) of a `failure_text` at the start of `message`, else None."""
    node, sep, rest = message.partition(': ')
    transition = rest.split(' ', 1)[0]
    if sep and transition in TRANSITIONS and rest.startswith(f'{transition} failed'):
        return node, transition
    return None


class LifecycleSequence:
    """The managed nodes in order and what is known of their states."""

    def __init__(self, node_names: Sequence[str], transition: Transition,
                 state: StateQuery | None = None,
                 log: Log = lambda level, text: None) -> None:
        names = list(node_names)
        if not names:
            raise ValueError('no nodes to manage')
        doubled = sorted({n for n in names if names.count(n) > 1})
        if doubled:
            raise ValueError(f'node named twice: {", ".join(doubled)}')
        self.node_names = tuple(names)
        self._transition, self._state, self._log = transition, state, log
        self.states: dict[str, str] = {n: UNCONFIGURED if state is None else 'unknown'
                                       for n in names}

    def current(self, node: str) -> str | None:
        """The node's state: asked (when a query was given), else as last seen."""
        if self._state is not None:
            found = self._state(node)
            self.states[node] = found if found is not None else 'unknown'
            return found
        return self.states[node]

    def _step(self, node: str, transition: str) -> tuple[bool, str]:
        self._log('info', f'{node}: {transition} ...')
        ok, message = self._transition(node, transition)
        if ok:
            self.states[node] = TARGET_STATE[transition]
            self._log('info', f'{node}: {transition} ok, {self.states[node]}')
        else:
            if self._state is not None:
                self.current(node)
            self._log('error', failure_text(node, transition, message))
        return ok, message

    def startup(self) -> Outcome:
        configured: list[str] = []
        activated: list[str] = []
        for transition, before, after, done in ((CONFIGURE, UNCONFIGURED, (INACTIVE, ACTIVE),
                                                 configured),
                                                (ACTIVATE, INACTIVE, (ACTIVE,), activated)):
            for node in self.node_names:
                state = self.current(node)
                if state in after:
                    continue
                if state != before:
                    reason = ('get_state did not answer' if state is None
                              else f'it is {state}, not {before}')
                    self._log('error', failure_text(node, transition, reason))
                    return self._roll_back(node, transition, reason, configured, activated)
                ok, message = self._step(node, transition)
                if not ok:
                    return self._roll_back(node, transition, message, configured, activated)
                done.append(node)
        text = 'active: ' + ', '.join(self.node_names)
        self._log('info', f'startup done, {text}')
        return Outcome(True, text)

    def _roll_back(self, node: str, transition: str, reason: str, configured: list[str],
                   activated: list[str]) -> Outcome:
        undone: list[str] = []
        problems: list[str] = []
        for undo, nodes in ((DEACTIVATE, activated), (CLEANUP, configured)):
            for name in reversed(nodes):
                ok, message = self._step(name, undo)
                (undone if ok else problems).append(
                    f'{name} {undo}' if ok else failure_text(name, undo, message))
        text = failure_text(node, transition, reason)
        if undone:
            text += '; rolled back: ' + ', '.join(undone)
        if problems:
            text += '; roll-back incomplete: ' + '; '.join(problems)
        self._log('error', f'startup failed, {text}')
        return Outcome(False, text, node, transition)

    def shutdown(self) -> Outcome:
        """Deactivate every active node, then clean up every inactive one, last node first;
        a failure does not stop the rest, the first one is named."""
        problems: list[tuple[str, str, str]] = []
        for transition, before in ((DEACTIVATE, ACTIVE), (CLEANUP, INACTIVE)):
            for node in reversed(self.node_names):
                state = self.current(node)
                if state is None:
                    problems.append((node, transition, 'get_state did not answer'))
                    self._log('error', failure_text(*problems[-1]))
                    continue
                if state != before:
                    continue
                ok, message = self._step(node, transition)
                if not ok:
                    problems.append((node, transition, message))
        if problems:
            node, transition, _ = problems[0]
            return Outcome(False, '; '.join(failure_text(*p) for p in problems), node,
                           transition)
        text = 'unconfigured: ' + ', '.join(reversed(self.node_names))
        self._log('info', f'shutdown done, {text}')
        return Outcome(True, text)


def managed_nodes(values: dict, bringup_file: str | None = None) -> list[str]:
    """The validated parameters' node list: `node_names`, else the lifecycle nodes of
    `bringup_variant` in bringup.yaml. ParameterError when neither names any node."""
    from atrv_bringup.description import BringupError, load_bringup
    from atrv_common.params import ParameterError

    names = list(values['node_names'])
    if names:
        if any(not n.strip('/') for n in names):
            raise ParameterError('node_names', f'empty node name in {names!r}')
        doubled = sorted({n for n in names if names.count(n) > 1})
        if doubled:
            raise ParameterError('node_names', f'names {", ".join(doubled)} twice')
        return names
    if not values['bringup_variant']:
        raise ParameterError('node_names', 'no nodes to manage: set node_names or '
                                           'bringup_variant')
    try:
        return list(load_bringup(values['bringup_variant'],
                                 bringup_file or values['bringup_file'] or None).lifecycle_nodes)
    except (BringupError, OSError) as exc:
        raise ParameterError('bringup_variant', str(exc)) from exc
