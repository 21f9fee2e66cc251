"""arm_driver lifecycle node: maps parameters, topics, services and timers onto ArmController.

configure: opens the CAN bus and the Firmata link, waits for the board to boot and confirm
every pin, checks each module's firmware and Config word, discovers/resets the modules, reads
their limits, brings the clutches to a known state and starts polling and /joint_states
(FAILURE, naming the device and what was missing, otherwise). activate: homes unhomed modules
and allows motion. deactivate: halts, refuses motion and puts the Firmata outputs into their
safe state (ArmController.safe_outputs). cleanup/shutdown, SIGINT and SIGTERM: the same, then
close the devices.
With `autostart` the node configures and activates itself once it spins.

/arm/gripper/attached (Bool, transient local) carries the grasp-contact sensor: published on
every change and every `attached_republish_s`; never published when no sensor is configured
(`grasp_sensor_pin` -1), so a subscriber can tell "no contact" from "cannot know".
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from atrv_common import diagnostics
from atrv_common.node_main import run_node
from atrv_common.ros_params import declare_params
from atrv_common.serial_link import LinkError
from clutch_arm_driver.arm_controller import ArmController, CommandRefused
from clutch_arm_driver.driver_config import PARAM_SPECS, DriverConfig, build_config
from clutch_arm_driver.firmata_link import FirmataLink
from clutch_arm_driver.powercube_bus import PowerCubeBus
from clutch_arm_driver.powercube_codec import PowerCubeError

_LEVELS = {'ok': diagnostics.OK, 'warn': diagnostics.WARN, 'error': diagnostics.ERROR}
ATTACHED_REPUBLISH_S = 1.0


def latched_qos() -> QoSProfile:
    return QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      reliability=ReliabilityPolicy.RELIABLE)


def trajectory_points(msg: JointTrajectory) -> list[tuple[float, dict[str, float]]]:
    """A JointTrajectory as [(time_from_start_s, {joint: target_rad})], for
    `ArmController.follow` (ramp moves through the points; velocities and accelerations in
    the message are not used). Raises CommandRefused for a malformed message."""
    names = list(msg.joint_names)
    if not names:
        raise CommandRefused('trajectory has no joint names')
    if len(set(names)) != len(names):
        raise CommandRefused('trajectory names a joint twice')
    if not msg.points:
        raise CommandRefused('trajectory has no points')
    points = []
    for i, point in enumerate(msg.points):
        if len(point.positions) != len(names):
            raise CommandRefused(f'point {i} has {len(point.positions)} positions for '
                                 f'{len(names)} joints')
        t = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        points.append((t, dict(zip(names, (float(p) for p in point.positions)))))
    return points


class ArmDriverNode(LifecycleNode):
    def __init__(self) -> None:
        super().__init__('arm_driver')
        self.values = declare_params(self, PARAM_SPECS)
        self.cfg: DriverConfig = build_config(self.values)
        self.bus: PowerCubeBus | None = None
        self.io: FirmataLink | None = None
        self.controller: ArmController | None = None
        self._group = ReentrantCallbackGroup()
        self._entities: list = []
        self._js_thread: threading.Thread | None = None
        self._js_stop = threading.Event()
        self._engaged_published: bool | None = None
        self._attached_published: bool | None = None
        self._attached_published_t = -float('inf')
        self._diag_lock = threading.Lock()
        self.js_pub = self.diag_pub = self.engaged_pub = self.attached_pub = None
        if self.cfg.autostart:
            self._autostart_timer = self.create_timer(
                0.05, self._autostart, callback_group=MutuallyExclusiveCallbackGroup())

    def _autostart(self) -> None:
        self._autostart_timer.cancel()
        try:
            configured = self.trigger_configure() == TransitionCallbackReturn.SUCCESS
            if configured:
                result = self.trigger_activate()
                self.get_logger().info(f'autostart: activate -> {result.name}')
        except _rclpy.RCLError as exc:  # a lifecycle manager got there first: its transition wins
            self.get_logger().warn(f'autostart skipped, transition already in progress: {exc}')
            return
        if not configured:
            self.get_logger().error('autostart: configure failed')

    # -- lifecycle -----------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the devices and start polling; FAILURE (with the reason logged) if they fail."""
        log = self.get_logger()
        cfg = self.cfg
        self.bus = PowerCubeBus(cfg.bus)
        joints = cfg.controller.joints
        self.io = FirmataLink(
            cfg.firmata_port, cfg.firmata_baudrate,
            output_pins=[j.solenoid_pin for j in joints if j.clutched] + [
                cfg.controller.magnet_pin],
            input_pins=[j.lock_sensor_pin for j in joints if j.clutched] + (
                [cfg.controller.grasp_sensor_pin]
                if cfg.controller.grasp_sensor_pin is not None else []),
            setup=cfg.firmata_setup)
        try:
            self.bus.open()
            self.io.open()
            if not self.io.wait_ready(self.io.setup_timeout_s):
                raise LinkError(f'Firmata board on {cfg.firmata_port}: {self.io.status()}')
            s = self.io.setup_stats
            log.info(f'Firmata board on {cfg.firmata_port} set up: firmware report '
                     f'{s.last_boot_wait_s:.2f} s after opening, {s.attempts} pin set-up(s)')
            self.controller = ArmController(self.bus, self.io, cfg.controller,
                                            log=lambda m: log.warn(m))
            self.controller.start_up()
        except (PowerCubeError, LinkError, CommandRefused) as exc:
            log.error(f'configure failed: {exc}')
            self._close_devices()
            return TransitionCallbackReturn.FAILURE
        self.controller.on_fault = self._on_fault
        self._create_ros_entities()
        self.controller.start_polling()
        self._js_stop.clear()
        self._js_thread = threading.Thread(target=self._joint_state_loop, daemon=True)
        self._js_thread.start()
        log.info('configured: modules ' + ', '.join(
            f'{j.name}={j.module_id}' for j in joints))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Home unhomed modules and allow motion; FAILURE if homing fails."""
        try:
            self.controller.activate()
        except (CommandRefused, PowerCubeError) as exc:
            self.get_logger().error(f'activate failed: {exc}')
            self.controller.active = False
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info('active')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Halt every module, refuse motion, Firmata outputs safe; always SUCCESS."""
        if self.controller is not None:
            self.controller.deactivate()
            self._safe_outputs()
        return TransitionCallbackReturn.SUCCESS

    def _safe_outputs(self) -> None:
        done = self.controller.safe_outputs()
        if done.startswith('safe state:'):
            self.get_logger().info(done)
        else:
            self.get_logger().warn(done)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop polling and publishing, close the devices."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _teardown(self) -> None:
        self._js_stop.set()
        if self._js_thread is not None:
            self._js_thread.join(timeout=2.0)
            self._js_thread = None
        if self.controller is not None:
            self.controller.stop_polling()
            try:
                self.controller.deactivate()
            except PowerCubeError:
                pass
            self._safe_outputs()
        for entity in self._entities:
            self._destroy(entity)
        self._entities.clear()
        self._close_devices()

    def _destroy(self, entity) -> None:
        for kind in ('publisher', 'subscription', 'service', 'timer'):
            fn = getattr(self, f'destroy_{kind}')
            try:
                if fn(entity):
                    return
            except (TypeError, AttributeError):
                continue

    def _close_devices(self) -> None:
        if self.io is not None:
            self.io.close()
        if self.bus is not None:
            self.bus.close()
        self.controller = None

    # -- ROS entities --------------------------------------------------------------------------
    def _create_ros_entities(self) -> None:
        g = self._group
        self.js_pub = self.create_publisher(JointState, '/joint_states', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.engaged_pub = self.create_publisher(Bool, '/arm/clutch/engaged', latched_qos())
        self._engaged_published = None
        self._entities += [self.js_pub, self.diag_pub, self.engaged_pub]
        if self.cfg.controller.grasp_sensor_pin is not None:
            self.attached_pub = self.create_publisher(Bool, '/arm/gripper/attached',
                                                      latched_qos())
            self._attached_published = None
            self._entities.append(self.attached_pub)
        self._entities += [
            self.create_subscription(JointTrajectory, '/arm/command', self._on_command, 10,
                                     callback_group=g),
            self.create_subscription(Bool, '/e_stop', self._on_e_stop, latched_qos(),
                                     callback_group=g),
            self.create_service(SetBool, '/arm/clutch/set_engaged', self._srv_engage,
                                callback_group=g),
            self.create_service(SetBool, '/arm/gripper/set_attached', self._srv_magnet,
                                callback_group=g),
            self.create_service(Trigger, '/arm/home', self._srv_trigger('home'),
                                callback_group=g),
            self.create_service(Trigger, '/arm/halt', self._srv_trigger('halt'),
                                callback_group=g),
            self.create_service(Trigger, '/arm/recover', self._srv_trigger('recover'),
                                callback_group=g),
            self.create_timer(1.0 / self.cfg.diagnostics_rate_hz, self._publish_diagnostics,
                              callback_group=MutuallyExclusiveCallbackGroup()),
        ]

    def _joint_state_loop(self) -> None:
        """Publish /joint_states on absolute deadlines (steady rate whatever the polls do)."""
        period = 1.0 / self.cfg.joint_state_rate_hz
        next_t = time.monotonic()
        while not self._js_stop.is_set():
            ctl = self.controller
            if ctl is None:
                return
            sample = ctl.sample()
            msg = JointState()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.name = list(sample.names)
            msg.position = list(sample.positions_rad)
            try:
                self.js_pub.publish(msg)
                engaged = ctl.clutch_engaged()
                if engaged != self._engaged_published:
                    self.engaged_pub.publish(Bool(data=engaged))
                    self._engaged_published = engaged
                self._publish_attached(ctl)
            except Exception:  # publisher destroyed during cleanup/shutdown
                return
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:  # fell far behind: do not burst to catch up
                next_t = time.monotonic()
            self._js_stop.wait(max(0.0, delay))

    def _publish_attached(self, ctl: ArmController) -> None:
        """/arm/gripper/attached on every change of the contact sensor and periodically."""
        if self.attached_pub is None:
            return
        attached = bool(ctl.grasp_attached())
        now = time.monotonic()
        if attached != self._attached_published \
                or now - self._attached_published_t >= ATTACHED_REPUBLISH_S:
            self.attached_pub.publish(Bool(data=attached))
            self._attached_published = attached
            self._attached_published_t = now

    # -- callbacks -----------------------------------------------------------------------------
    def _on_command(self, msg: JointTrajectory) -> None:
        ctl = self.controller
        if ctl is None:
            return
        try:
            ctl.follow(trajectory_points(msg))
        except CommandRefused as exc:
            ctl.stats.last_refusal = str(exc)
            self.get_logger().warn(f'/arm/command refused: {exc}')

    def _on_e_stop(self, msg: Bool) -> None:
        if self.controller is not None:
            self.get_logger().warn(f'e-stop {"LATCHED" if msg.data else "released"}')
            self.controller.set_e_stop(bool(msg.data))
            self._publish_diagnostics()

    def _srv_engage(self, request: SetBool.Request, response: SetBool.Response):
        response.success, response.message = self.controller.set_engaged(bool(request.data))
        if not response.success:
            self.get_logger().warn(f'set_engaged({request.data}) failed: {response.message}')
        return response

    def _srv_magnet(self, request: SetBool.Request, response: SetBool.Response):
        response.success, response.message = self.controller.set_magnet(bool(request.data))
        text = f'set_attached({request.data}): {response.message}'
        if response.success:  # one call site per severity (rclpy requires it)
            self.get_logger().info(text)
        else:
            self.get_logger().warn(text)
        return response

    def _srv_trigger(self, what: str):
        def handler(request: Trigger.Request, response: Trigger.Response):
            ctl = self.controller
            try:
                response.success, response.message = getattr(ctl, what)()
            except PowerCubeError as exc:
                response.success, response.message = False, str(exc)
            self.get_logger().info(f'/arm/{what}: {response.success} {response.message}')
            return response
        return handler

    def _on_fault(self, joint: str, reason: str) -> None:
        self.get_logger().error(f'{joint}: {reason}')
        self._publish_diagnostics()

    # -- diagnostics ---------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        ctl, bus, io = self.controller, self.bus, self.io
        if ctl is None or self.diag_pub is None:
            return
        with self._diag_lock:
            statuses = []
            for j in ctl.config.joints:
                level, message, values = ctl.module_report(j.name)
                if ctl.e_stopped and level == 'warn':
                    message += ' (e-stop)'
                statuses.append(diagnostics.status(
                    f'arm_driver: {j.name} module', f'powercube:{j.module_id}', _LEVELS[level],
                    message, values))
            bus_values = bus.stats.as_dict()
            bus_values.update(interface=self.cfg.bus.interface, channel=self.cfg.bus.channel,
                              bitrate=self.cfg.bus.bitrate)
            bus_state = ('closed' if not bus.is_open else
                         'open' if bus.link_up else 'interface lost, reopening')
            statuses.append(diagnostics.status('arm_driver: CAN bus',
                                               f'can:{self.cfg.bus.channel}',
                                               diagnostics.OK if bus_state == 'open'
                                               else diagnostics.ERROR, bus_state, bus_values))
            io_values = io.link_stats()
            for j in ctl.config.joints:
                if j.clutched:
                    io_values[f'{j.name}_solenoid'] = str(io.output_level(j.solenoid_pin))
                    io_values[f'{j.name}_pin_locked'] = str(io.digital_read(j.lock_sensor_pin))
            io_values['magnet'] = str(io.output_level(ctl.config.magnet_pin))
            if ctl.has_grasp_sensor:
                io_values['grasp_contact'] = str(io.digital_read(ctl.config.grasp_sensor_pin))
            io_level = diagnostics.OK if io.ready else diagnostics.ERROR
            statuses.append(diagnostics.status(
                'arm_driver: I/O bridge', f'firmata:{self.cfg.firmata_port}', io_level,
                io.status(), io_values))
            level, message, values = ctl.grasp_report()
            statuses.append(diagnostics.status(
                'arm_driver: gripper', f'firmata:{self.cfg.firmata_port}', _LEVELS[level],
                message, values))
            ctl_values = ctl.stats.as_dict()
            ctl_values.update(active=ctl.active, e_stopped=ctl.e_stopped,
                              clutch_engaged=ctl.clutch_engaged(),
                              grasp_attached=ctl.grasp_attached(),
                              fault=ctl.fault_reason() or 'none',
                              trajectory_points_pending=ctl.trajectory_points_pending)
            fault = ctl.fault_reason()
            level = diagnostics.ERROR if fault else (
                diagnostics.WARN if ctl.e_stopped or not ctl.active else diagnostics.OK)
            statuses.append(diagnostics.status(
                'arm_driver: controller', 'clutch_arm_driver', level,
                fault or ('e-stop latched' if ctl.e_stopped else
                          'active' if ctl.active else 'inactive'), ctl_values))
            try:
                self.diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(),
                                                        statuses))
            except Exception as exc:  # during teardown
                self.get_logger().debug(f'diagnostics not published: {exc}')


def main(args=None) -> int:
    # _teardown: every exit path leaves the arm halted and the devices closed
    return run_node(ArmDriverNode, name='arm_driver', stop=ArmDriverNode._teardown, threads=4,
                    args=args)

