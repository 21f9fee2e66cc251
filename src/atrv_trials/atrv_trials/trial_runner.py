"""The demo's and sweep's own rclpy node: is a part up, ask the lifecycle manager to bring the
drivers up, start a trial, follow its phase and door angle, wait for the result and the
recorder's file."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from atrv_bringup.description import NodeSpec
from atrv_trials.spun_node import SpunNode
from atrv_trials.trial_stack import NOT_READY, START, START_FROM_GRASP

_LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      reliability=ReliabilityPolicy.RELIABLE)


class TrialRunner(SpunNode):
    def __init__(self, domain_id: int, name: str = 'door_trials') -> None:
        super().__init__(domain_id, name)
        self.lock = threading.Lock()
        self.phase: str | None = None
        self.phase_history: list[str] = []
        self.door_angle_rad: float | None = None
        self.result: DiagnosticStatus | None = None
        self.result_stamp = 0.0
        self.recording: str | None = None
        self.recording_history: list[str] = []
        self.recorder_phase: str | None = None   # the phase the recorder last received
        self.start_asked_s = 0.0                  # monotonic time of the last start call
        n = self.node
        n.create_subscription(String, '/door_opening/phase', self._on_phase, _LATCHED)
        n.create_subscription(Float64, '/door_opening/door_angle', self._on_angle, 10)
        n.create_subscription(DiagnosticStatus, '/door_opening/result', self._on_result,
                              _LATCHED)
        n.create_subscription(String, '/trial_recorder/recording', self._on_recording, _LATCHED)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        for service in (START, START_FROM_GRASP):     # discovered while the stack comes up
            self.client(Trigger, service)

    # -- callbacks -----------------------------------------------------------------------------
    def _on_phase(self, msg: String) -> None:
        with self.lock:
            self.phase = msg.data
            self.phase_history.append(msg.data)

    def _on_angle(self, msg: Float64) -> None:
        with self.lock:
            self.door_angle_rad = msg.data

    def _on_result(self, msg: DiagnosticStatus) -> None:
        with self.lock:
            self.result = msg
            self.result_stamp = time.monotonic()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'trial_recorder':
                values = {kv.key: kv.value for kv in status.values}
                with self.lock:
                    self.recorder_phase = values.get('last_phase') or None

    def recorder_follows_phases(self) -> bool:
        """True once the recorder reports the same phase we see: its subscription is matched,
        so it cannot miss the start of the next trial."""
        with self.lock:
            return self.phase is not None and self.recorder_phase == self.phase

    def _on_recording(self, msg: String) -> None:
        with self.lock:
            self.recording = msg.data
            self.recording_history.append(msg.data)

    # -- graph and services --------------------------------------------------------------------
    def is_up(self, part: NodeSpec) -> bool:
        """On the graph, and for the parts a trial depends on, ready: a node is on the graph
        before its constructor has made its publishers and subscriptions."""
        names = {(ns.rstrip('/') + '/' + n) for n, ns in
                 self.node.get_node_names_and_namespaces()}
        if part.fq_name not in names:
            return False
        with self.lock:
            phase_seen, recording_seen = self.phase is not None, self.recording is not None
        if part.name == 'sim_world':
            # its node joins the graph before the world and the device links exist; the ground
            # truth publisher comes after them, and the drivers open those links at once
            return self.node.count_publishers('/sim/ground_truth') > 0
        if part.name == 'door_opener':
            return phase_seen  # its latched phase reached us
        if part.name == 'trial_recorder':
            subscribers = self.node.get_subscriptions_info_by_topic('/door_opening/phase')
            return recording_seen and any(i.node_name == part.name for i in subscribers)
        if part.name == 'lifecycle_manager':
            # the client made now has time to be discovered before ~/startup is called
            return self.client(Trigger, f'{part.fq_name}/startup').service_is_ready()
        return True

    def startup(self, manager: NodeSpec, timeout_s: float = 120.0,
                resend_s: float = 30.0) -> tuple[bool, str]:
        """The lifecycle manager's ~/startup: (success, its message). Sent again when no reply
        came in `resend_s`: a startup leaves active nodes alone, so a second one only finishes
        the first (the manager runs them one after the other) or fails the same way."""
        reply = self.call_service(Trigger, f'{manager.fq_name}/startup', Trigger.Request(),
                                  timeout_s, resend_s=resend_s)
        if reply is None:
            return False, f'{manager.fq_name}/startup did not answer within {timeout_s:.0f} s'
        return bool(reply.success), reply.message

    def start_trial(self, timeout_s: float = 10.0, service: str = START) -> tuple[bool, str]:
        """Call /door_opening/start (or `service`, e.g. START_FROM_GRASP). A start is not safe
        to repeat, so a lost reply is judged by the phase: door_opener leaves 'idle' only for a
        trial it accepted."""
        with self.lock:
            seen = len(self.phase_history)
        self.start_asked_s = time.monotonic()
        reply = self.call_service(Trigger, service, Trigger.Request(), timeout_s)
        if reply is not None:
            return bool(reply.success), reply.message
        with self.lock:
            began = [p for p in self.phase_history[seen:] if p != 'idle']
        if began:
            return True, f'(reply lost; door_opener went to {began[0]!r})'
        return False, f'{service} did not answer'

    def start_trial_when_ready(self, ready_timeout_s: float,
                               on_wait: Callable[[str], None] | None = None,
                               poll_s: float = 0.2, service: str = START) -> tuple[bool, str]:
        """start_trial, asked again while door_opener answers that it is not ready yet (its
        inputs are still coming up: `NOT_READY[service]`) for at most ready_timeout_s; any other
        answer is final. on_wait hears each such answer (e.g. to check the stack is alive and
        say why it waits)."""
        deadline = time.monotonic() + ready_timeout_s
        while True:
            ok, message = self.start_trial(service=service)
            if ok or not message.startswith(NOT_READY[service]) or \
                    time.monotonic() > deadline:
                return ok, message
            if on_wait is not None:
                on_wait(message)
            time.sleep(poll_s)

    def wait_result_after(self, t_s: float, timeout_s: float,
                          while_waiting: Callable[[], None] | None = None,
                          poll_s: float = 0.05) -> bool:
        """Wait for a result that arrived after `t_s` (monotonic) for at most `timeout_s`
        from then; `while_waiting` runs at every poll (e.g. to raise if the stack died)."""
        while self.result_stamp <= t_s:
            if while_waiting is not None:
                while_waiting()
            if time.monotonic() - t_s > timeout_s:
                return False
            time.sleep(poll_s)
        return True

    def snapshot(self) -> tuple[str | None, float | None]:
        with self.lock:
            return self.phase, self.door_angle_rad
