"""base_bridge lifecycle node: ROS topics, parameters and timers mapped onto BaseController.

Lifecycle (rclpy.lifecycle), each callback returning SUCCESS or FAILURE:
- configure: validate parameters (an invalid one fails, naming it), open the rFLEX port (a
  missing device fails with the path), request reports; create topics and the resend timer;
- activate: release the brake (not while the e-stop or a bumper latch holds) and start driving
  from the command mux;
- deactivate: zero at the e-stop deceleration, the brake once still; commands are ignored;
- cleanup / shutdown: the full rFLEX stop sequence, port closed.
With `autostart: true` the node configures and activates itself (there is no lifecycle manager
here); otherwise drive it through /base_bridge/change_state.
Every exit path (Ctrl-C, exceptions) runs the stop sequence.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, String

from atrv_base_bridge.codec import RflexLinkError
from atrv_base_bridge.controller import BaseController
from atrv_base_bridge.link import RflexLink
from atrv_base_bridge.mux import AUTONOMY, TELEOP
from atrv_base_bridge.odometry import OdometryEstimate
from atrv_base_bridge.params import SPECS, controller_config
from atrv_common import diagnostics
from atrv_common.node_main import run_node
from atrv_common.params import ParameterError
from atrv_common.ros_params import declare_params

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
# Best effort matches both reliable and best-effort publishers (joystick drivers use either).
COMMAND_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
_RX_ERROR_KEYS = ('checksum_errors', 'framing_errors', 'bytes_discarded')


class BaseBridgeNode(LifecycleNode):
    def __init__(self) -> None:
        super().__init__('base_bridge')
        self.params: dict | None = None
        self.param_error: ParameterError | None = None
        try:
            self.params = declare_params(self, SPECS)
            controller_config(self.params)
        except ParameterError as exc:
            self.param_error = exc
        self.lifecycle_state = 'unconfigured'
        self.fault = ''  # why the last configure failed, shown in /diagnostics
        self.controller: BaseController | None = None
        self.link: RflexLink | None = None
        self._entities: list = []
        self._last_source = ''
        self._last_bumper: bool | None = None
        self._last_rx_errors = 0
        period = self.params['diagnostics_period_s'] if self.params else 1.0
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(period, self._publish_diagnostics)

    @property
    def autostart(self) -> bool:
        if self.params is not None:
            return self.params['autostart']
        override = getattr(self, '_parameter_overrides', {}).get('autostart')
        return bool(override.value) if override is not None else False

    # -- lifecycle -----------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """SUCCESS with the port open and topics up; FAILURE (nothing left open) otherwise."""
        if self.param_error is not None:
            return self._fail(f'invalid parameters: {self.param_error}')
        p = self.params
        controller = BaseController(controller_config(p), time.monotonic, self._publish_odom)
        link = RflexLink(p['port'], p['baudrate'], stuffing=p['tx_stuffing'],
                         on_packet=controller.on_packet, on_connect=controller.on_connect,
                         write_gap_s=p['write_gap_s'], reconnect_max_s=p['reconnect_max_s'])
        controller.attach(link)
        self.controller = controller
        try:
            link.open()
        except RflexLinkError as exc:
            self.controller = None
            return self._fail(f"cannot open the rFLEX port (parameter 'port' = "
                              f"{p['port']!r}): {exc}")
        self.link = link
        self._odom_pub = self.create_lifecycle_publisher(Odometry, '/odom', 10)
        self._source_pub = self.create_lifecycle_publisher(String, '/base/active_source',
                                                           LATCHED)
        self._bumper_pub = self.create_lifecycle_publisher(Bool, '/base/bumper', LATCHED)
        self._entities = [
            self.create_subscription(Twist, '/cmd_vel', self._on_autonomy, COMMAND_QOS),
            self.create_subscription(Twist, '/teleop/cmd_vel', self._on_teleop, COMMAND_QOS),
            self.create_subscription(Bool, '/e_stop', self._on_e_stop, LATCHED),
            self.create_timer(p['resend_period_s'], self._tick),
        ]
        self.fault = ''
        self.lifecycle_state = 'inactive'
        self.get_logger().info(f"configured: rFLEX on {p['port']}")
        return TransitionCallbackReturn.SUCCESS

    def _fail(self, message: str) -> TransitionCallbackReturn:
        self.fault = message
        self.get_logger().error(f'configure failed: {message}')
        self._publish_diagnostics()
        return TransitionCallbackReturn.FAILURE

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """SUCCESS: the mux drives from now on; the brake is released unless the e-stop or a
        bumper latch holds the base."""
        self.controller.activate()
        self.lifecycle_state = 'active'
        self._last_source = ''
        self._last_bumper = None
        self.get_logger().info('active: driving' if not self.controller.holding()
                               else 'active: held by the e-stop / bumper latch, brake on')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """SUCCESS: zero sent at the e-stop deceleration; the brake follows once the base is
        still (or after e_stop_brake_timeout_s)."""
        self.controller.deactivate()
        self._publish_source('none')  # while the lifecycle publisher is still enabled
        self.lifecycle_state = 'inactive'
        self.get_logger().info('inactive: base stopping, brake once still')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """SUCCESS: stop sequence sent, port closed, topics gone."""
        self.release_hardware()
        self.lifecycle_state = 'unconfigured'
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release_hardware()
        self.lifecycle_state = 'finalized'
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release_hardware()
        self.lifecycle_state = 'unconfigured'
        return TransitionCallbackReturn.SUCCESS

    def release_hardware(self) -> None:
        """Leave the robot stopped and the port closed; safe to call twice."""
        controller, link, self.controller, self.link = self.controller, self.link, None, None
        if controller is not None:
            controller.shutdown()
        if link is not None:
            link.close()
        for entity in self._entities:
            if hasattr(entity, 'cancel'):
                self.destroy_timer(entity)
            else:
                self.destroy_subscription(entity)
        self._entities = []
        for name in ('_odom_pub', '_source_pub', '_bumper_pub'):
            pub = getattr(self, name, None)
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
                setattr(self, name, None)

    # -- callbacks -----------------------------------------------------------------------------
    def _command(self, source: str, msg: Twist) -> None:
        controller = self.controller
        if controller is None:
            return
        if not controller.command(source, msg.linear.x, msg.angular.z):
            self.get_logger().warn(
                f'rejected non-finite {source} command ({msg.linear.x}, {msg.angular.z}); '
                f'{controller.mux.stats.rejected_non_finite} so far',
                throttle_duration_sec=1.0)
        self._publish_source(controller.last_output.source)

    def _on_autonomy(self, msg: Twist) -> None:
        self._command(AUTONOMY, msg)

    def _on_teleop(self, msg: Twist) -> None:
        self._command(TELEOP, msg)

    def _on_e_stop(self, msg: Bool) -> None:
        if self.controller is None:
            return
        self.controller.set_e_stop(bool(msg.data))
        self.get_logger().warn('e-stop ENGAGED' if msg.data else 'e-stop released')
        self._tick()

    def _tick(self) -> None:
        controller = self.controller
        if controller is None:
            return
        out = controller.tick()
        if self.lifecycle_state == 'active':
            self._publish_source(out.source)
            self._publish_bumper(controller.bumper_pressed())

    def _publish_source(self, source: str) -> None:
        pub = getattr(self, '_source_pub', None)
        if pub is not None and source != self._last_source and self.lifecycle_state == 'active':
            self._last_source = source
            pub.publish(String(data=source))

    def _publish_bumper(self, pressed: bool) -> None:
        pub = getattr(self, '_bumper_pub', None)
        if pub is not None and pressed != self._last_bumper:
            self._last_bumper = pressed
            pub.publish(Bool(data=pressed))
            if pressed:
                self.get_logger().warn('bumper pressed' + (
                    ': base stopped, latched until /e_stop false with the bumper clear'
                    if self.params['bumper_latch'] and self.params['bumper_stop'] else ''))

    def _publish_odom(self, est: OdometryEstimate) -> None:
        """Called on the link's reader thread for each completed report period."""
        pub = getattr(self, '_odom_pub', None)
        if pub is None or self.params is None:
            return
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.params['odom_frame']
        msg.child_frame_id = self.params['base_frame']
        msg.pose.pose.position.x = est.x_m
        msg.pose.pose.position.y = est.y_m
        msg.pose.pose.orientation.z = math.sin(est.yaw_rad / 2.0)
        msg.pose.pose.orientation.w = math.cos(est.yaw_rad / 2.0)
        msg.pose.covariance = list(est.pose_covariance)
        msg.twist.twist.linear.x = est.v_mps
        msg.twist.twist.angular.z = est.w_radps
        msg.twist.covariance = list(est.twist_covariance)
        pub.publish(msg)

    # -- diagnostics ---------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        p = self.params or {}
        hardware_id = p.get('hardware_id', 'atrv-rflex')
        values: dict[str, object] = {'lifecycle_state': self.lifecycle_state,
                                     'port': p.get('port', '')}
        level, message = diagnostics.OK, self.lifecycle_state
        link, controller = self.link, self.controller
        if self.fault:
            level, message = diagnostics.ERROR, f'configure failed: {self.fault}'
        elif link is None or controller is None:
            level, message = diagnostics.WARN, 'not configured'
        else:
            stats = link.statistics()
            values.update(stats)
            values.update(controller.status())
            rx_errors = sum(int(stats[k]) for k in _RX_ERROR_KEYS)
            new_errors, self._last_rx_errors = rx_errors - self._last_rx_errors, rx_errors
            age = controller.report_age_s()
            values['report_age_s'] = 'never' if age is None else f'{age:.3f}'
            gap_s, rflex_gap_s = controller.take_report_gaps()
            values['report_gap_max_s'] = f'{gap_s:.3f}'
            values['rflex_report_gap_max_s'] = f'{rflex_gap_s:.3f}'
            if not link.connected:
                level, message = diagnostics.ERROR, f"rFLEX port down: {stats['last_error']}"
            elif self.lifecycle_state == 'active' and (age is None or
                                                       age > p['odom_stale_s']):
                level, message = diagnostics.ERROR, 'no odometry reports from the rFLEX'
            elif new_errors > 0:
                level, message = diagnostics.WARN, f'{new_errors} bad bytes/frames on the line'
            elif controller.bumper_latched:
                level, message = diagnostics.WARN, 'bumper latched: release /e_stop to clear'
            elif controller.state.brake_on and self.lifecycle_state == 'active':
                level, message = diagnostics.WARN, 'brake on'
        status = diagnostics.status('base_bridge: rflex', hardware_id, level, message, values)
        self._diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [status]))


def _autostart(node: BaseBridgeNode) -> None:
    if node.autostart and node.trigger_configure() == TransitionCallbackReturn.SUCCESS:
        node.trigger_activate()


def main(args=None) -> int:
    # release_hardware: zero speed + brake on, whatever state the node was in
    return run_node(BaseBridgeNode, name='base_bridge', on_start=_autostart,
                    stop=BaseBridgeNode.release_hardware, args=args)

