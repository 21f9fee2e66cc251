"""trial_recorder: one MCAP file per trial from raw CDR subscriptions.

Thin node: topic discovery, QoS matching and callbacks here; file format in `mcap_writer`,
start/stop decisions in `recording.TrialControl`. Each configured topic is subscribed once its
first publisher appears, with that publisher's type and a QoS compatible with every publisher
(transient local when all offer it, so latched values arrive); the phase and result topics are
subscribed at once with the contract's latched QoS because they drive the recording.
Latched topics' last values are written at the head of each new file.

Services (std_srvs/Trigger): ~/start, ~/stop for manual recordings. The current file's path is
latched on ~/recording (std_msgs/String, '' when idle). Health: the status named
`trial_recorder` on /diagnostics, at 1 Hz and on every change (`recording.RecorderHealth`):
message recording / idle / 'error: ...', keys state, file, messages_written, last_error; a
failed create, write, flush or close is ERROR until the next file opens.
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from std_msgs.msg import String
from std_srvs.srv import Trigger

from atrv_common import diagnostics
from atrv_common.node_main import run_node
from atrv_common.params import ParamSpec
from atrv_common.ros_params import declare_params
from atrv_recorder.mcap_writer import (
    COMPRESSIONS,
    McapTrialError,
    MessageDefinitionError,
    QosProfile,
    TrialWriter,
)
from atrv_recorder.recording import (
    START,
    STOP,
    RecorderHealth,
    TrialControl,
    outcome_metadata,
    parse_key_values,
    trial_file_name,
)

PHASE_TOPIC = '/door_opening/phase'
RESULT_TOPIC = '/door_opening/result'
DEFAULT_TOPICS = [
    '/joint_states', '/odom', '/cmd_vel', '/teleop/cmd_vel', PHASE_TOPIC,
    '/door_opening/door_angle', RESULT_TOPIC, '/arm/clutch/engaged', '/diagnostics',
    '/sim/ground_truth', '/sim/events',
    # what a 3D viewer needs besides the transforms (`door_trials analyze --replay` adds them)
    '/robot_description', '/door_opening/scene',
]
DIAGNOSTIC_NAME = 'trial_recorder'
CONTROL_TYPES = {PHASE_TOPIC: 'std_msgs/msg/String',
                 RESULT_TOPIC: 'diagnostic_msgs/msg/DiagnosticStatus'}

PARAMS = [
    ParamSpec('output_dir', 'string', 'trials', 'directory for the trial files (created)'),
    ParamSpec('file_prefix', 'string', 'trial', 'file name prefix'),
    ParamSpec('topics', 'string_array', DEFAULT_TOPICS, 'topics to record'),
    ParamSpec('chunk_size_bytes', 'int', 256 * 1024, 'uncompressed bytes per MCAP chunk',
              min=4096, max=64 * 1024 * 1024),
    ParamSpec('compression', 'string', 'zstd', 'chunk compression', choices=tuple(COMPRESSIONS)),
    ParamSpec('flush_interval_s', 'double', 1.0,
              'close and flush the open chunk at least this often (bounds crash loss)',
              min=0.05, max=60.0),
    ParamSpec('tail_s', 'double', 1.0,
              'keep recording this long after done/aborted and the result', min=0.0, max=60.0),
    ParamSpec('result_wait_s', 'double', 30.0,
              'after done/aborted, wait at most this long for /door_opening/result (an abort '
              "publishes it after its clean-up; above door_opener's abort_cleanup_timeout_s)",
              min=0.0, max=600.0),
    ParamSpec('follow_phases', 'bool', True, 'start/stop with /door_opening/phase'),
    ParamSpec('discovery_period_s', 'double', 0.25, 'how often to look for new publishers',
              min=0.05, max=10.0),
    ParamSpec('behavior_node', 'string', '/door_opener',
              'node whose parameters are stored as trial metadata ("" = none)'),
    ParamSpec('trial_parameters', 'string_array', [],
              'extra key=value pairs stored in every file\'s "trial" metadata'),
]

def _message_class(type_name: str) -> Any:
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _policy_word(policy: Any) -> str:
    return policy.name.lower() if policy is not None else 'unknown'


def _offered(info: Any) -> QosProfile:
    qos = info.qos_profile
    return QosProfile(
        history=_policy_word(qos.history), depth=int(qos.depth),
        reliability=_policy_word(qos.reliability), durability=_policy_word(qos.durability),
        deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=_policy_word(qos.liveliness),
        liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def subscription_qos(offered: list[QosProfile]) -> QoSProfile:
    """A QoS that matches every offering publisher (rosbag2's rule): reliable / transient local
    only when all publishers offer it."""
    reliable = bool(offered) and all(p.reliability == 'reliable' for p in offered)
    latched = bool(offered) and all(p.durability == 'transient_local' for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=100,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class TrialRecorder(Node):
    def __init__(self) -> None:
        super().__init__('trial_recorder')
        self.cfg = declare_params(self, PARAMS)
        self.trial_parameters = parse_key_values(self.cfg['trial_parameters'])
        self.output_dir = Path(self.cfg['output_dir']).expanduser().resolve()
        self.control = TrialControl(tail_s=self.cfg['tail_s'],
                                    follow_phases=self.cfg['follow_phases'],
                                    result_wait_s=self.cfg['result_wait_s'])
        self.writer: TrialWriter | None = None
        self.trial_index = 0
        self.subscriptions_by_topic: dict[str, Any] = {}
        self.topic_types: dict[str, str] = {}
        self.latched: dict[str, tuple[bytes, int, int]] = {}
        self.latched_topics: set[str] = set()
        self.result: DiagnosticStatus | None = None
        self.stats = {'messages': 0, 'write_errors': 0, 'files': 0, 'bad_topics': 0}
        self._warned: set[str] = set()
        self.write_error = ''  # the current file's last failure; cleared when a file opens
        self.last_file = ''
        # Made once, so they are discovered long before a trial asks (a fresh client is rarely
        # ready at once, and its first reply can be lost).
        behavior = self.cfg['behavior_node'].rstrip('/')
        self._param_clients = (
            (self.create_client(ListParameters, f'{behavior}/list_parameters'),
             self.create_client(GetParameters, f'{behavior}/get_parameters'))
            if behavior else None)

        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.recording_pub = self.create_publisher(String, '~/recording', latched)
        self.recording_pub.publish(String(data=''))
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/start', self._srv_start)
        self.create_service(Trigger, '~/stop', self._srv_stop)
        control_qos = QoSProfile(depth=20, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for topic, type_name in CONTROL_TYPES.items():
            if topic in self.cfg['topics'] or self.cfg['follow_phases']:
                self._subscribe(topic, type_name, control_qos)
                self.latched_topics.add(topic)
        self.create_timer(self.cfg['discovery_period_s'], self._discover)
        self.create_timer(0.05, self._housekeeping)
        self.create_timer(1.0, self._publish_diagnostics)
        self._discover()
        self.get_logger().info(
            f'recording {len(self.cfg["topics"])} topics into {self.output_dir} '
            f'({self.cfg["compression"]}, {self.cfg["chunk_size_bytes"]} B chunks)')

    # -- subscriptions ------------------------------------------------------------------------
    def _discover(self) -> None:
        for topic in self.cfg['topics']:
            if topic in self.subscriptions_by_topic:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            types = sorted({i.topic_type for i in infos})
            if len(types) > 1:
                self._warn_once(topic, f'{topic} has publishers of several types {types}: '
                                'not recorded')
                continue
            offered = [_offered(i) for i in infos]
            qos = subscription_qos(offered)
            if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                self.latched_topics.add(topic)
            self._subscribe(topic, types[0], qos)

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        try:
            msg_class = _message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self.stats['bad_topics'] += 1
            self._warn_once(topic, f'{topic}: type {type_name} cannot be loaded ({exc})')
            return
        self.topic_types[topic] = type_name
        self.subscriptions_by_topic[topic] = self.create_subscription(
            msg_class, topic, lambda data, info, t=topic: self._on_message(t, data, info), qos,
            raw=True)
        if self.writer is not None:
            self._add_topic(topic)
        self.get_logger().debug(f'subscribed {topic} [{type_name}]')

    def _offered_now(self, topic: str) -> list[QosProfile]:
        return [_offered(i) for i in self.get_publishers_info_by_topic(topic)]

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        received_ns = int(info.get('received_timestamp') or time.time_ns())
        source_ns = int(info.get('source_timestamp') or received_ns)
        if topic == PHASE_TOPIC:
            phase = deserialize_message(data, String).data
            self._apply(self.control.on_phase(phase, time.monotonic()), received_ns)
        elif topic == RESULT_TOPIC and self.writer is not None:
            self.result = deserialize_message(data, DiagnosticStatus)
            self._apply(self.control.on_result(time.monotonic()))
        if self.writer is not None and topic in self.writer.channels:
            try:
                self.writer.write(topic, data, received_ns, source_ns)
                self.stats['messages'] += 1
            except (OSError, McapTrialError) as exc:
                self._write_failed(f'write to {self.writer.path} failed: {exc}', 'write')
        if topic in self.latched_topics:
            self.latched[topic] = (bytes(data), received_ns, source_ns)

    # -- trial files --------------------------------------------------------------------------
    def _apply(self, actions: list[str], at_ns: int | None = None) -> None:
        for action in actions:
            if action == STOP:
                self._close()
            elif action == START:
                self._open('service' if self.control.manual else 'phase', at_ns)

    def _open(self, trigger: str, at_ns: int | None = None) -> str:
        """Open the next trial file; `at_ns` is the trigger's receive time (default now)."""
        self._close()
        self.trial_index += 1
        path = self.output_dir / trial_file_name(self.cfg['file_prefix'], time.time(),
                                                 self.trial_index)
        try:
            self.writer = TrialWriter(path, chunk_size_bytes=self.cfg['chunk_size_bytes'],
                                      compression=self.cfg['compression'],
                                      flush_interval_s=self.cfg['flush_interval_s'])
        except (OSError, McapTrialError) as exc:
            self._write_failed(f'cannot create {path}: {exc}')
            return ''
        self.write_error = ''
        self.result = None
        self.stats['files'] += 1
        start_ns = at_ns if at_ns is not None else time.time_ns()
        self.writer.add_metadata('trial', {
            **self.trial_parameters,
            'trial_index': self.trial_index, 'trigger': trigger, 'start_time_ns': start_ns,
            'recorder_node': self.get_fully_qualified_name(),
            'topics': ','.join(self.cfg['topics']),
            'behavior_node': self.cfg['behavior_node'],
        })
        for topic in self.subscriptions_by_topic:
            self._add_topic(topic)
        for topic, (data, _received_ns, source_ns) in self.latched.items():
            if topic in self.writer.channels:
                # the latched state at trial start, stamped just ahead of the trigger
                self.writer.write(topic, data, start_ns - 1, source_ns)
        self._snapshot_behavior_parameters(self.writer)
        self.recording_pub.publish(String(data=str(path)))
        self.get_logger().info(f'trial {self.trial_index}: recording to {path}')
        self._publish_diagnostics()
        return str(path)

    def _add_topic(self, topic: str) -> None:
        assert self.writer is not None
        try:
            offered = self._offered_now(topic)
            self.writer.add_topic(topic, self.topic_types[topic], offered)
        except MessageDefinitionError as exc:
            self.stats['bad_topics'] += 1
            self._warn_once(topic, f'{topic} not recorded: {exc}')

    def _close(self) -> str:
        writer, self.writer = self.writer, None
        if writer is None:
            return ''
        try:
            if self.result is not None:
                r = self.result
                writer.add_metadata('outcome', outcome_metadata(
                    r.level[0] if isinstance(r.level, bytes) else int(r.level), r.name,
                    r.message, [(kv.key, kv.value) for kv in r.values]))
            writer.add_metadata('recording', {
                'stop_time_ns': time.time_ns(),
                'messages': sum(writer.message_counts.values()),
                **{f'count:{t}': n for t, n in writer.message_counts.items()}})
            writer.close()
        except (OSError, McapTrialError) as exc:
            self._write_failed(f'closing {writer.path} failed: {exc}')
        self.last_file = str(writer.path)
        self.recording_pub.publish(String(data=''))
        self.get_logger().info(f'trial file closed: {writer.path} '
                               f'({sum(writer.message_counts.values())} messages)')
        self._publish_diagnostics()
        return str(writer.path)

    def _snapshot_behavior_parameters(self, writer: TrialWriter) -> None:
        """Store the behavior node's parameters (its trial settings) as metadata, when it
        answers; asynchronous so a missing behavior node never blocks a recording."""
        if self._param_clients is None:
            return
        node = self.cfg['behavior_node'].rstrip('/')
        lister, getter = self._param_clients
        if not (lister.service_is_ready() and getter.service_is_ready()):
            return

        def got_values(future, names) -> None:
            try:
                values = future.result().values
                if self.writer is writer:
                    writer.add_metadata(f'parameters:{node}', {
                        n: repr(parameter_value_to_python(v)) for n, v in zip(names, values)})
            except Exception as exc:  # noqa: BLE001 - a failed snapshot is only logged
                self._warn_once('params', f'parameters of {node} not stored: {exc}')

        def got_names(future) -> None:
            try:
                names = list(future.result().result.names)
            except Exception as exc:  # noqa: BLE001
                self._warn_once('params', f'parameters of {node} not listed: {exc}')
                return
            getter.call_async(GetParameters.Request(names=names)).add_done_callback(
                lambda f: got_values(f, names))

        lister.call_async(ListParameters.Request()).add_done_callback(got_names)

    # -- services, timers ---------------------------------------------------------------------
    def _srv_start(self, _request, response):
        self._apply(self.control.on_manual_start())
        response.success = self.writer is not None
        response.message = str(self.writer.path) if self.writer else 'could not create file'
        return response

    def _srv_stop(self, _request, response):
        if not self.control.recording:
            response.success, response.message = False, 'not recording'
            return response
        self._apply(self.control.on_manual_stop())
        response.success, response.message = True, self.last_file
        return response

    def _housekeeping(self) -> None:
        self._apply(self.control.poll(time.monotonic()))
        if self.writer is not None:
            try:
                self.writer.flush_if_due()
            except (OSError, McapTrialError) as exc:
                self._write_failed(f'flush of {self.writer.path} failed: {exc}', 'flush')

    def _write_failed(self, text: str, warn_key: str | None = None) -> None:
        """A file could not be created, written, flushed or closed: ERROR on /diagnostics."""
        self.stats['write_errors'] += 1
        first = not self.write_error
        self.write_error = text
        if warn_key is None:
            self.get_logger().error(text)
        else:
            self._warn_once(warn_key, text)
        if first:
            self._publish_diagnostics()

    def health(self) -> RecorderHealth:
        writer = self.writer
        return RecorderHealth(file=str(writer.path) if writer else '',
                              messages_written=sum(writer.message_counts.values()) if writer
                              else 0, error=self.write_error)

    def _publish_diagnostics(self) -> None:
        health = self.health()
        values = {**health.values(), 'recording': health.file,
                  # lets an orchestrator see that the phase subscription is matched
                  'last_phase': self.control.last_phase or '',
                  'subscribed_topics': len(self.subscriptions_by_topic), **self.stats}
        status = diagnostics.status(DIAGNOSTIC_NAME, 'mcap', health.level, health.message,
                                    values)
        self.diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [status]))

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def shutdown(self) -> None:
        self._close()


def main(args: list[str] | None = None) -> int:
    # shutdown: a clean stop writes the summary and footer
    return run_node(TrialRecorder, name='trial_recorder', stop=TrialRecorder.shutdown, args=args)


if __name__ == '__main__':
    raise SystemExit(main(sys.argv))
