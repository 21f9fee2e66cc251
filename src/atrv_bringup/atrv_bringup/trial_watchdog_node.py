"""trial_watchdog: latches /e_stop when door_opener dies mid-trial (thin node over
`behavior_watch.BehaviorWatch`).

In: door_opener's `door_opener` status on /diagnostics (2 Hz), /door_opening/phase and
/door_opening/result (latched), /e_stop. Out: /e_stop (std_msgs/Bool, transient local) True on
a trip, so base_bridge stops the base and arm_driver holds the arm, the magnet and the
clutches; after the e-stop is released its own latched value follows (False), so a late
subscriber never sees a stale stop from it. /diagnostics: the `trial_watchdog` status (ERROR
"door_opener lost in phase X; e-stop latched" from the trip until the release) at
`diagnostics_period_s` and at once on a trip; the log says the same.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, String

from atrv_bringup.behavior_watch import PARAMS, BehaviorWatch
from atrv_common import diagnostics
from atrv_common.node_main import run_node
from atrv_common.ros_params import declare_params

BEHAVIOR_STATUS = 'door_opener'
DIAGNOSTIC_NAME = 'trial_watchdog'


class TrialWatchdog(Node):
    def __init__(self) -> None:
        super().__init__('trial_watchdog')
        self.params = declare_params(self, PARAMS)
        self.watch = BehaviorWatch(self.params['liveness_timeout_s'])
        self._published_stop = False
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._e_stop_pub = self.create_publisher(Bool, '/e_stop', latched)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        self.create_subscription(String, '/door_opening/phase',
                                 lambda m: self.watch.on_phase(m.data, time.monotonic()),
                                 latched)
        self.create_subscription(DiagnosticStatus, '/door_opening/result',
                                 lambda _m: self.watch.on_result(time.monotonic()), latched)
        self.create_subscription(Bool, '/e_stop', self._on_e_stop, latched)
        self.create_timer(self.params['poll_period_s'], self._poll)
        self.create_timer(self.params['diagnostics_period_s'], self._publish_diagnostics)
        self.get_logger().info(
            f'watching door_opener: e-stop after {self.watch.liveness_timeout_s:g} s of '
            'silence in a trial')

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == BEHAVIOR_STATUS:
                phase = next((kv.value for kv in status.values if kv.key == 'phase'), '')
                self.watch.on_status(phase, time.monotonic())

    def _on_e_stop(self, msg: Bool) -> None:
        tripped = self.watch.trip is not None
        self.watch.on_e_stop(bool(msg.data))
        if tripped and self.watch.trip is None:
            self.get_logger().info('e-stop released: watching door_opener again')
            if self._published_stop:
                self._published_stop = False
                self._e_stop_pub.publish(Bool(data=False))

    def _poll(self) -> None:
        trip = self.watch.poll(time.monotonic())
        if trip is None:
            return
        self._e_stop_pub.publish(Bool(data=True))
        self._published_stop = True
        self.get_logger().error(f'{trip.message} (silent {trip.silent_s:.2f} s)')
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        level, message, values = self.watch.report(time.monotonic())
        status = diagnostics.status(DIAGNOSTIC_NAME, 'door_opener', level, message, values)
        self._diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [status]))


def main(args: list[str] | None = None) -> int:
    return run_node(TrialWatchdog, name='trial_watchdog', args=args)


if __name__ == '__main__':
    raise SystemExit(main(sys.argv))
