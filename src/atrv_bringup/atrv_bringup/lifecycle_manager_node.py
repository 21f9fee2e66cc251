"""lifecycle_manager: brings the stack's lifecycle nodes up and down in order (nav2 semantics).

Thin node over `LifecycleSequence`: its transitions are lifecycle_msgs/ChangeState calls to
`<node>/change_state` and its state queries `<node>/get_state`, each with a timeout (a reply
that does not come is judged by the state the node is in afterwards). Services
(std_srvs/Trigger): ~/startup configures every node in order, then activates every node in
order, and on a failure rolls back what it did; ~/shutdown deactivates, then cleans up, in
reverse order. The reply's message names the node and the transition that failed. With
`autostart` it runs startup once it spins. /diagnostics carries the managed nodes' states.
"""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from atrv_bringup.lifecycle_sequence import (
    ACTIVATE,
    CLEANUP,
    CONFIGURE,
    DEACTIVATE,
    PARAMS,
    TARGET_STATE,
    LifecycleSequence,
    Outcome,
    managed_nodes,
)
from atrv_common import diagnostics
from atrv_common.node_main import run_node
from atrv_common.ros_params import declare_params

_TRANSITION_IDS = {CONFIGURE: Transition.TRANSITION_CONFIGURE,
                   ACTIVATE: Transition.TRANSITION_ACTIVATE,
                   DEACTIVATE: Transition.TRANSITION_DEACTIVATE,
                   CLEANUP: Transition.TRANSITION_CLEANUP}
# a get_state reply that does not come within this is asked again (the query is safe to repeat)
_GET_STATE_RESEND_S = 1.0


def _service_prefix(node: str) -> str:
    return node if node.startswith('/') else '/' + node


class LifecycleManagerNode(Node):
    def __init__(self) -> None:
        super().__init__('lifecycle_manager')
        self.params = declare_params(self, PARAMS)
        names = managed_nodes(self.params)
        clients = ReentrantCallbackGroup()
        self._change = {n: self.create_client(ChangeState, f'{_service_prefix(n)}/change_state',
                                              callback_group=clients) for n in names}
        self._get = {n: self.create_client(GetState, f'{_service_prefix(n)}/get_state',
                                           callback_group=clients) for n in names}
        self.sequence = LifecycleSequence(names, self._transition, self._get_state, self._log)
        self.last: tuple[str, Outcome] | None = None
        serial = MutuallyExclusiveCallbackGroup()   # one startup or shutdown at a time
        self.create_service(Trigger, '~/startup', self._on_startup, callback_group=serial)
        self.create_service(Trigger, '~/shutdown', self._on_shutdown, callback_group=serial)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(self.params['diagnostics_period_s'], self._publish_diagnostics)
        self._autostart_timer = None
        if self.params['autostart']:
            self._autostart_timer = self.create_timer(0.0, self._autostart,
                                                      callback_group=serial)
        self.get_logger().info('managing, in this order: ' + ', '.join(names))

    # -- what the sequence calls ----------------------------------------------------------------
    def _log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy refuses a second severity from the same line
        if level == 'error':
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)

    def _call(self, client, request, timeout_s: float):
        """The reply, or None after `timeout_s` (a late reply is dropped)."""
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout_s):
            client.remove_pending_request(future)
            return None
        return future.result()

    def _get_state(self, node: str) -> str | None:
        client = self._get[node]
        wait_s = self.params['service_timeout_s']
        if not client.wait_for_service(timeout_sec=wait_s):
            return None
        for _ in range(max(1, int(wait_s / _GET_STATE_RESEND_S))):
            reply = self._call(client, GetState.Request(), _GET_STATE_RESEND_S)
            if reply is not None:
                return reply.current_state.label
        return None

    def _transition(self, node: str, transition: str) -> tuple[bool, str]:
        client = self._change[node]
        wait_s, timeout_s = self.params['service_timeout_s'], self.params['transition_timeout_s']
        if not client.wait_for_service(timeout_sec=wait_s):
            return False, f'no {client.srv_name} service within {wait_s:g} s'
        request = ChangeState.Request(transition=Transition(id=_TRANSITION_IDS[transition]))
        reply = self._call(client, request, timeout_s)
        if reply is not None and reply.success:
            return True, ''
        # not safe to resend: judged by the state the node is in now
        state = self._get_state(node)
        if reply is None:
            if state == TARGET_STATE[transition]:
                return True, 'reply lost, state reached'
            return False, f'no reply within {timeout_s:g} s (state {state or "unknown"})'
        return False, f'the node refused it (state {state or "unknown"}; its log says why)'

    # -- services ---------------------------------------------------------------------------------
    def _run(self, request: str) -> Outcome:
        outcome = self.sequence.startup() if request == 'startup' else self.sequence.shutdown()
        self.last = (request, outcome)
        self._publish_diagnostics()
        return outcome

    def _on_startup(self, request, response):
        outcome = self._run('startup')
        response.success, response.message = outcome.ok, outcome.message
        return response

    def _on_shutdown(self, request, response):
        outcome = self._run('shutdown')
        response.success, response.message = outcome.ok, outcome.message
        return response

    def _autostart(self) -> None:
        self._autostart_timer.cancel()
        self._run('startup')

    def _publish_diagnostics(self) -> None:
        if self.last is None:
            level, message = diagnostics.WARN, 'waiting for ~/startup'
        else:
            request, outcome = self.last
            if not outcome.ok:
                level, message = diagnostics.ERROR, f'{request} failed: {outcome.message}'
            elif request == 'startup':
                level, message = diagnostics.OK, outcome.message
            else:
                level, message = diagnostics.WARN, f'shut down ({outcome.message})'
        values = dict(self.sequence.states)
        status = diagnostics.status('lifecycle_manager', self.get_fully_qualified_name(), level,
                                    message, values)
        self._diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [status]))


def main(args=None) -> int:
    return run_node(LifecycleManagerNode, name='lifecycle_manager', threads=4, args=args)

