"""door_opener node: maps parameters, topics, services and a timer onto the Sequencer.

All decisions are in the ROS-free `Sequencer` (sequencer.py and the parts it names); callbacks
here only store the latest message under a lock (or forward a start/abort request), and a timer
at `tick_hz` builds an Observation and ticks.
Service calls to the arm driver are asynchronous: the sequencer polls the futures on later
ticks, so nothing here ever blocks the executor.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from atrv_common import diagnostics
from atrv_common.config_files import config_file_parameter
from atrv_common.node_main import run_node
from atrv_common.params import ParameterError
from atrv_common.profiles import load_objects
from atrv_common.ros_params import declare_params
from door_opening_behavior import conversions
from door_opening_behavior.approach import ApproachConfig, Pose2D
from door_opening_behavior.door_estimator import plan_from_grasp, plan_trial
from door_opening_behavior.drive_strategy import drive_strategy_name
from door_opening_behavior.grasp_search import SearchConfig
from door_opening_behavior.input_watch import ATTACHED, JOINT_STATES, InputWatch, WatchConfig
from door_opening_behavior.kinematics import load_robot
from door_opening_behavior.opener_params import PARAMS, course_correction_for
from door_opening_behavior.scene import door_in_odom_of, scene_markers
from door_opening_behavior.sequencer import Observation, Sequencer, SequencerConfig, TrialPlan

# Period of the 'door_opener' status on /diagnostics: trial_watchdog judges door_opener alive
# by its freshness (atrv_bringup.behavior_watch.BEHAVIOR_STATUS_PERIOD_S).
STATUS_PERIOD_S = 0.5


def _auto_or_float(name: str, text: str) -> float | None:
    if text.strip().lower() == 'auto':
        return None
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(name, f"expected a number (rad/m) or 'auto', got {text!r}") from None
    if not math.isfinite(value):
        raise ParameterError(name, f'must be finite, got {text!r}')
    return value


def build_config(p: dict[str, Any], profile_course_correction: bool = False) -> SequencerConfig:
    """Node parameters -> SequencerConfig (pure, so a params file can be checked in a test);
    `course_correction` auto is per pose where `profile_course_correction` (the object
    profile's) allows it, else off (`course_correction_for`)."""
    approach = ApproachConfig(
        max_speed_mps=p['approach_speed_mps'], max_accel_mps2=p['approach_accel_mps2'],
        max_turn_rate_radps=p['approach_turn_rate_radps'],
        max_turn_accel_radps2=p['approach_turn_accel_radps2'],
        position_tolerance_m=p['approach_position_tolerance_m'],
        heading_tolerance_rad=p['approach_heading_tolerance_rad'],
        standoff_m=p['approach_standoff_m'])
    keys = ('drive_speed_mps', 'drive_accel_mps2', 'arm_move_duration_s',
            'joint_tolerance_rad', 'approach_timeout_s', 'position_arm_timeout_s',
            'grasp_timeout_s', 'disengage_timeout_s', 'drive_away_timeout_s',
            'release_timeout_s', 'reengage_timeout_s', 'abort_cleanup_timeout_s',
            'release_settle_s', 'odom_timeout_s', 'source_grace_s', 'progress_tolerance_m',
            'breakaway_joint_tolerance_rad', 'workspace_margin_m', 'workspace_creep_mps',
            'odom_late_s', 'stopped_speed_mps', 'stopped_turn_rate_radps', 'stopped_dwell_s',
            'backoff_m', 'backoff_speed_mps')
    try:
        search = SearchConfig(
            along_m=p['grasp_search_along_m'], across_m=p['grasp_search_across_m'],
            step_m=p['grasp_search_step_m'], standoff_m=p['grasp_search_standoff_m'],
            speed_mps=p['grasp_search_speed_mps'],
            contact_latency_s=p['grasp_search_contact_latency_s'],
            reposition_speed_mps=p['grasp_search_reposition_speed_mps'])
    except ValueError as exc:
        raise ParameterError('grasp_search_along_m', str(exc)) from exc
    course = course_correction_for(p['course_correction'], profile_course_correction)
    return SequencerConfig(approach=approach, grasp_search=search, course_correction=course,
                           **{k: p[k] for k in keys})


SCENE_RATE_HZ = 10.0


def build_watch_config(p: dict[str, Any]) -> WatchConfig:
    """Node parameters -> the input watch's WatchConfig (pure)."""
    keys = ('joint_states_timeout_s', 'attached_timeout_s', 'diagnostics_timeout_s',
            'recorder_timeout_s', 'teleop_hold_s')
    # the sequencer's rule for a stall of this process (a tick later than half the timeout)
    return WatchConfig(stall_gap_s=p['odom_timeout_s'] / 2, **{k: p[k] for k in keys})


class _Call:
    """A service call in flight, as the sequencer's Request."""

    def __init__(self, future=None, failure: str = '') -> None:
        self._future = future
        self._failure = failure

    def done(self) -> bool:
        return self._future is None or self._future.done()

    def result(self) -> tuple[bool, str]:
        if self._future is None:
            return False, self._failure
        exc = self._future.exception()
        if exc is not None:
            return False, f'service call failed: {exc}'
        resp = self._future.result()
        return bool(resp.success), str(resp.message)


class DoorOpenerNode(Node):
    def __init__(self) -> None:
        super().__init__('door_opener')
        self.params = declare_params(self, PARAMS)
        p = self.params
        self._theta3 = _auto_or_float('theta3_0', p['theta3_0'])
        self._gamma = _auto_or_float('gamma', p['gamma'])
        self._target = _auto_or_float('success_target', p['success_target'])
        objects = load_objects(config_file_parameter('doors_file', p['doors_file'], 'doors.yaml'))
        if p['object_profile'] not in objects:
            raise ParameterError('object_profile', f"{p['object_profile']!r} is not one of "
                                                   f"{', '.join(objects)}")
        self._profile = objects[p['object_profile']]
        self._robot_profile = load_robot(
            config_file_parameter('robot_file', p['robot_file'], 'robot.yaml'))
        self._door = Pose2D(p['door_x_m'], p['door_y_m'], p['door_yaw_rad'])
        self.config = build_config(p, self._profile.course_correction)
        # Plan once now so a bad combination fails at start-up, not at the first trial; the
        # planner's pick is kept (the parameters are read-only): a start request then only
        # builds a fresh plan around it, fast enough not to starve the odometry callback.
        first = self._make_plan()
        self._picked = (first.theta3_0_rad, first.gamma_rad, first.drive_speed_mps,
                        first.planned_by, first.asked_theta3_0_rad)

        self._lock = threading.Lock()
        self._odom = None
        self._joints: dict[str, float] | None = None
        self._clutch: bool | None = None
        self._source: str | None = None
        self._e_stop: bool | None = None
        self._attached: bool | None = None      # None: no grasp sensor heard from
        self._watch = InputWatch(build_watch_config(p))

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self._cmd_pub = self.create_publisher(Twist, '/cmd_vel', 10)
        self._arm_pub = self.create_publisher(JointTrajectory, '/arm/command', 10)
        self._phase_pub = self.create_publisher(String, '/door_opening/phase', latched)
        self._angle_pub = self.create_publisher(Float64, '/door_opening/door_angle', 10)
        self._result_pub = self.create_publisher(DiagnosticStatus, '/door_opening/result',
                                                 latched)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._clutch_cli = self.create_client(SetBool, '/arm/clutch/set_engaged')
        self._gripper_cli = self.create_client(SetBool, '/arm/gripper/set_attached')
        self._halt_cli = self.create_client(Trigger, '/arm/halt')
        self.create_subscription(Odometry, '/odom', self._on_odom, qos_profile_sensor_data)
        self.create_subscription(JointState, '/joint_states', self._on_joints,
                                 qos_profile_sensor_data)
        self.create_subscription(Bool, '/arm/clutch/engaged', self._on_clutch, latched)
        self.create_subscription(Bool, '/arm/gripper/attached', self._on_attached, latched)
        self.create_subscription(String, '/base/active_source', self._on_source, 10)
        self.create_subscription(Bool, '/e_stop', self._on_e_stop, latched)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        self.create_service(Trigger, '/door_opening/start', self._on_start)
        self.create_service(Trigger, '/door_opening/start_from_grasp', self._on_start_from_grasp)
        self.create_service(Trigger, '/door_opening/abort', self._on_abort)

        self.sequencer = Sequencer(self.config)
        self.sequencer.setup(self)
        self._last_phase = None
        self._published_result = None
        self._rejected_odom = 0
        self._publish_phase()
        self.create_timer(1.0 / p['tick_hz'], self._tick)
        self.create_timer(STATUS_PERIOD_S, self._report)

        # The trial's scene for a 3D viewer (scene.py): latched, re-sent when it changes.
        self._scene_pub = self.create_publisher(MarkerArray, '/door_opening/scene', latched)
        self._scene_key = None
        self.create_timer(1.0 / SCENE_RATE_HZ, self._publish_scene)

        self.get_logger().info(f'door_opener ready: {self._profile.name}, door at '
                               f'{self._door}, theta3_0={p["theta3_0"]}, gamma={p["gamma"]}, '
                               f'course_correction {p["course_correction"]}: drive-away '
                               f'{drive_strategy_name(self.config, first)}')

    def _make_plan(self) -> TrialPlan:
        p = self.params
        kwargs = dict(accel_mps2=p['drive_accel_mps2'], success_target=self._target,
                      wrist_pitch_rad=p['wrist_pitch_rad'],
                      max_hand_tilt_rad=p['max_hand_tilt_rad'],
                      min_standoff_m=p['approach_standoff_m'],
                      magnet_standoff_m=self.config.grasp_search.standoff_m,
                      course_correction=self.config.course_correction,
                      magnet_hold_force_n=p['magnet_hold_force_n'],
                      min_reach_slack_m=p['min_reach_slack_m'])
        picked = getattr(self, '_picked', None)
        if picked is not None:
            theta3, gamma, speed, planned_by, asked = picked
            plan = plan_trial(self._profile, self._robot_profile, self._door, theta3, gamma,
                              speed_mps=speed or p['drive_speed_mps'], **kwargs)
            return dataclasses.replace(plan, planned_by=planned_by, asked_theta3_0_rad=asked)
        return plan_trial(self._profile, self._robot_profile, self._door, self._theta3,
                          self._gamma, speed_mps=p['drive_speed_mps'], **kwargs)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -- callbacks: store the latest, nothing else ---------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        sample = conversions.odom_to_sample(msg, self._now_s())
        with self._lock:
            if sample is None:
                self._rejected_odom += 1
            else:
                self._odom = sample

    def _on_joints(self, msg: JointState) -> None:
        joints = conversions.joint_state_to_dict(msg)
        now = self._now_s()
        with self._lock:
            self._joints = {**(self._joints or {}), **joints}
            self._watch.heard(JOINT_STATES, now)

    def _on_clutch(self, msg: Bool) -> None:
        with self._lock:
            self._clutch = bool(msg.data)

    def _on_attached(self, msg: Bool) -> None:
        now = self._now_s()
        with self._lock:
            self._attached = bool(msg.data)
            self._watch.heard(ATTACHED, now)

    def _on_source(self, msg: String) -> None:
        now = self._now_s()
        with self._lock:
            self._source = msg.data
            self._watch.source(msg.data, now)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = self._now_s()
        with self._lock:
            for st in msg.status:
                self._watch.status(st.name, conversions.status_level(st), st.message,
                                   conversions.status_values(st), now)

    def _on_e_stop(self, msg: Bool) -> None:
        with self._lock:
            self._e_stop = bool(msg.data)

    def _observe(self) -> Observation:
        with self._lock:
            now = self._now_s()
            return Observation(now_s=now, odom=self._odom,
                               joints=dict(self._joints) if self._joints else None,
                               clutch_engaged=self._clutch, active_source=self._source,
                               e_stop=self._e_stop, grasp_attached=self._attached,
                               health=self._watch.health(now))

    def _on_start(self, request, response):
        try:
            plan = self._make_plan()
        except (ValueError, ArithmeticError) as exc:
            response.success, response.message = False, f'no plan: {exc}'
            return response
        response.success, response.message = self.sequencer.start(plan, self._observe())
        self.get_logger().info(f'start: {response.message}')
        self._publish_phase()
        return response

    def _on_start_from_grasp(self, request, response):
        """The operator placed the robot and put the magnet on the handle: infer the door from
        the arm, plan the drive from here (refused when it is predicted to fall short), and
        start at grasp. The door pose parameters are not used."""
        p = self.params
        obs = self._observe()
        refusal = self.sequencer.refusal(obs)
        if refusal is None and obs.odom is None:
            refusal = 'no /odom received'
        start = None
        if refusal is None:
            try:
                start = plan_from_grasp(
                    self._profile, self._robot_profile, obs.odom.pose, obs.joints or {},
                    speed_mps=p['drive_speed_mps'], accel_mps2=p['drive_accel_mps2'],
                    success_target=self._target, wrist_pitch_rad=p['wrist_pitch_rad'],
                    course_correction=self.config.course_correction,
                    magnet_hold_force_n=p['magnet_hold_force_n'])
            except (ValueError, ArithmeticError) as exc:
                refusal = f'no plan from the grasp: {exc}'
            else:
                refusal = start.refusal
        if refusal is None:
            # the plan can take a second (a course-corrected drive): start on what is true now
            response.success, response.message = self.sequencer.start_from_grasp(
                start.plan, self._observe())
        else:
            response.success, response.message = False, refusal
        self.get_logger().info(f'start_from_grasp: {response.message}')
        self._publish_phase()
        return response

    def _on_abort(self, request, response):
        response.success, response.message = self.sequencer.request_abort(
            'abort requested (/door_opening/abort)', self._observe())
        self._publish_phase()
        self._publish_result()
        return response

    # -- RobotInterface for the sequencer -------------------------------------------------------
    def drive(self, speed_mps: float, turn_rate_radps: float) -> None:
        self._cmd_pub.publish(conversions.twist(speed_mps, turn_rate_radps))

    def move_arm(self, positions_rad, duration_s: float) -> None:
        self._arm_pub.publish(conversions.joint_trajectory(positions_rad, duration_s))

    def _call(self, client, request) -> _Call:
        if not client.service_is_ready():
            return _Call(failure=f'service {client.srv_name} not available')
        return _Call(client.call_async(request))

    def set_clutch_engaged(self, engaged: bool) -> _Call:
        return self._call(self._clutch_cli, SetBool.Request(data=engaged))

    def set_gripper_attached(self, attached: bool) -> _Call:
        return self._call(self._gripper_cli, SetBool.Request(data=attached))

    def halt_arm(self) -> _Call:
        return self._call(self._halt_cli, Trigger.Request())

    # -- timers ----------------------------------------------------------------------------------
    def _publish_phase(self) -> None:
        phase = self.sequencer.phase
        if phase != self._last_phase:
            self._last_phase = phase
            self._phase_pub.publish(String(data=phase.value))
            self.get_logger().info(f'phase: {phase.value}')

    def _tick(self) -> None:
        stalls = self.sequencer.stalls
        out = self.sequencer.tick(self._observe())
        if self.sequencer.stalls != stalls:
            self.get_logger().warn(
                f'tick {self.sequencer.stall_gap_s:.2f} s after the previous one: this process '
                f'was stalled; odometry gets its full timeout again from now '
                f'({self.sequencer.stalls} stalls so far)')
        self._publish_phase()
        if out.opening is not None and self.sequencer.busy:
            self._angle_pub.publish(Float64(data=float(out.opening)))
        self._publish_result()

    def _publish_result(self) -> None:
        """Publish a result the sequencer has not had published yet, whichever call made it:
        an abort with nothing to undo (say, in the approach) finishes inside the abort
        service's callback, not in a tick."""
        result = self.sequencer.last_result
        if result is None or result is self._published_result:
            return
        self._published_result = result
        self._result_pub.publish(conversions.result_status(result))
        text = (f'result: {result.outcome}: {result.reason}'
                + (f' (unresolved: {"; ".join(result.unresolved)})'
                   if result.unresolved else ''))
        if result.success:  # one call site per severity: rclpy raises otherwise
            self.get_logger().info(text)
        else:
            self.get_logger().warn(text)

    def _report(self) -> None:
        seq = self.sequencer
        with self._lock:
            rejected = self._rejected_odom
        level = diagnostics.OK
        if seq.last_result is not None and seq.last_result.outcome == 'aborted':
            level = diagnostics.WARN
        st = diagnostics.status('door_opener', 'door_opening', level, seq.phase.value, {
            'phase': seq.phase.value, 'object': self._profile.name,
            'last_outcome': seq.last_result.outcome if seq.last_result else '',
            'grasp_attached': 'unknown (no sensor)' if self._attached is None
            else str(self._attached),
            'rejected_odom': rejected, 'stalls': seq.stalls})
        self._diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [st]))

    def _publish_scene(self) -> None:
        try:
            trial = self.sequencer.trial
        except RuntimeError:        # no trial yet: nothing is planned
            return
        plan = trial.plan
        key = (id(plan), None if trial.opening is None else round(trial.opening, 3),
               round(trial.max_opening, 3))
        if key == self._scene_key:
            return
        self._scene_key = key
        try:
            door = door_in_odom_of(self._profile, self._robot_profile, plan.grasp_pose,
                                   plan.theta3_0_rad, plan.gamma_rad)
            markers = scene_markers(self._profile, door, opening=trial.opening,
                                    drive_path=plan.drive_path,
                                    predicted_opening=plan.predicted_max_opening,
                                    reached_opening=trial.max_opening if trial.drive else None)
        except (ValueError, ArithmeticError) as exc:   # a picture must never stop a trial
            self.get_logger().warn(f'no scene for this trial: {exc}', once=True)
            return
        self._scene_pub.publish(conversions.marker_array(
            markers, self.get_clock().now().to_msg()))

    def shutdown(self) -> None:
        """Leave the base commanded to zero whatever happens to the process."""
        try:
            self.drive(0.0, 0.0)
        except Exception:  # shutting down: the context may already be gone
            pass


def main(args=None) -> int:
    # shutdown publishes a zero /cmd_vel: every exit path leaves the base commanded to stop
    return run_node(DoorOpenerNode, name='door_opener', stop=DoorOpenerNode.shutdown, args=args)

