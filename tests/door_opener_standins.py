"""Stand-ins for the arm driver and the base bridge, speaking their real ROS interface.

The door_opener node is tested on its own against these: real services
(/arm/clutch/set_engaged, /arm/gripper/set_attached, /arm/halt) and real topics (/odom,
/base/active_source, /arm/clutch/engaged latched, /joint_states with NaN for free joints,
/arm/gripper/attached latched as the grasp-contact sensor reports it, on a change and every
second) offered by the test process over DDS. The base is a kinematic unicycle integrating
/cmd_vel (the mux: teleop or e-stop wins over autonomy); the arm ramps to /arm/command targets
and refuses to move with a clutch open. They are boundary doubles: the behaviour under test
only ever talks to the drivers through these names.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import yaml
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from atrv_common.profiles import load_objects
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_robot
from door_opening_behavior.sequencer import TrialPlan
from rosharness import CONFIG, latched_qos, wait_until

JOINTS = ('base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint')
ATTACHED_REPUBLISH_S = 1.0
DOOR = Pose2D(1.0, -1.5, 0.0)
FAST = {'arm_move_duration_s': 0.5, 'release_settle_s': 0.2, 'approach_speed_mps': 0.5}


def opener_params_file(tmp_path: Path, **overrides) -> Path:
    """door_opener's sim.yaml parameters with the door at DOOR and quick arm moves, plus
    `overrides`, as a params file in `tmp_path`."""
    base = yaml.safe_load((CONFIG / 'sim.yaml').read_text())['door_opener']['ros__parameters']
    base.update({'door_x_m': DOOR.x_m, 'door_y_m': DOOR.y_m, 'door_yaw_rad': DOOR.yaw_rad,
                 'doors_file': str(CONFIG / 'doors.yaml'),
                 'robot_file': str(CONFIG / 'robot.yaml'), **FAST, **overrides})
    path = tmp_path / 'door_opener.yaml'
    path.write_text(yaml.safe_dump({'door_opener': {'ros__parameters': base}}))
    return path


def near_grasp(theta3: float | None = None, gamma: float | None = None,
               profile: str = 'human', ahead_m: float = 0.6, side_m: float = 0.03,
               turn_rad: float = 0.05) -> tuple[Pose2D, TrialPlan]:
    """A start pose `ahead_m` along the grasp pose's heading and a little off it, with the
    trial's plan: the approach backs the base into the grasp pose, so this is a short approach
    (about 3 s at 0.5 m/s). A pose behind the grasp pose makes the approach loop round."""
    plan = plan_trial(load_objects(CONFIG / 'doors.yaml')[profile],
                      load_robot(CONFIG / 'robot.yaml'), DOOR, theta3, gamma,
                      speed_mps=1.0, accel_mps2=1.0)
    return plan.grasp_pose.compose(Pose2D(ahead_m, side_m, turn_rad)), plan


def at_grasp(theta3: float | None = None,
             gamma: float | None = None) -> tuple[Pose2D, TrialPlan]:
    """The stand-in base already on the grasp pose: the approach ends at once, for the tests
    about what comes after it."""
    return near_grasp(theta3, gamma, ahead_m=0.0, side_m=0.0, turn_rad=0.0)


class StandInDrivers:
    def __init__(self, node, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0,
                 rate_hz: float = 100.0, grasp_sensor: bool = True) -> None:
        self.node = node
        self.lock = threading.Lock()
        self.x, self.y, self.yaw = x_m, y_m, yaw_rad
        self.v = self.w = 0.0
        self.cmd = (0.0, 0.0)
        self.cmd_time = -math.inf
        self.cmd_log: list[tuple[float, float, float]] = []     # (monotonic, v, w)
        self.teleop = False
        self.e_stop = False
        self.joint = {j: 0.0 for j in JOINTS}
        self.target = dict(self.joint)
        self.clutch_engaged = True
        self.magnet = False
        self.calls: list[tuple[str, bool | None]] = []
        self.refuse_reengage = False
        self._dt = 1.0 / rate_hz
        self._last = time.monotonic()
        self._attached_t = -math.inf
        self.odom_pub = node.create_publisher(Odometry, '/odom', 10)
        self.js_pub = node.create_publisher(JointState, '/joint_states', 10)
        self.source_pub = node.create_publisher(String, '/base/active_source', 10)
        self.clutch_pub = node.create_publisher(Bool, '/arm/clutch/engaged', latched_qos())
        self.e_stop_pub = node.create_publisher(Bool, '/e_stop', latched_qos())
        self.attached_pub = (node.create_publisher(Bool, '/arm/gripper/attached', latched_qos())
                             if grasp_sensor else None)
        node.create_subscription(Twist, '/cmd_vel', self._on_cmd, 10)
        node.create_subscription(JointTrajectory, '/arm/command', self._on_arm, 10)
        node.create_service(SetBool, '/arm/clutch/set_engaged', self._on_clutch)
        node.create_service(SetBool, '/arm/gripper/set_attached', self._on_gripper)
        node.create_service(Trigger, '/arm/halt', self._on_halt)
        self.clutch_pub.publish(Bool(data=True))
        node.create_timer(self._dt, self._step)

    # -- driver side ---------------------------------------------------------------------------
    def _on_cmd(self, msg: Twist) -> None:
        with self.lock:
            self.cmd = (msg.linear.x, msg.angular.z)
            self.cmd_time = time.monotonic()
            self.cmd_log.append((self.cmd_time, msg.linear.x, msg.angular.z))

    def _on_arm(self, msg: JointTrajectory) -> None:
        with self.lock:
            if not self.clutch_engaged:
                return                                  # refused: a clutch is open
            for name, pos in zip(msg.joint_names, msg.points[-1].positions):
                self.target[name] = pos

    def _on_clutch(self, req, resp):
        with self.lock:
            self.calls.append(('clutch', req.data))
            if req.data and self.refuse_reengage:
                resp.success, resp.message = False, 'wrist_yaw_joint not at its lock angle'
                return resp
            self.clutch_engaged = bool(req.data)
        self.clutch_pub.publish(Bool(data=self.clutch_engaged))
        resp.success, resp.message = True, 'ok'
        return resp

    def _on_gripper(self, req, resp):
        with self.lock:
            self.calls.append(('gripper', req.data))
            self.magnet = bool(req.data)
        if self.attached_pub is not None:
            self.attached_pub.publish(Bool(data=self.magnet))
        resp.success, resp.message = True, 'ok'
        return resp

    def _on_halt(self, req, resp):
        with self.lock:
            self.calls.append(('halt', None))
            self.target = dict(self.joint)
        resp.success, resp.message = True, 'halted'
        return resp

    def source(self) -> str:
        if self.e_stop:
            return 'e_stop'
        if self.teleop:
            return 'teleop'
        return 'autonomy' if time.monotonic() - self.cmd_time < 0.25 else 'none'

    def set_e_stop(self, on: bool) -> None:
        with self.lock:
            self.e_stop = on
        self.e_stop_pub.publish(Bool(data=on))

    def _step(self) -> None:
        now = time.monotonic()
        dt = min(0.05, now - self._last)
        self._last = now
        with self.lock:
            src = self.source()
            self.v, self.w = self.cmd if src == 'autonomy' else (0.0, 0.0)
            self.x += self.v * dt * math.cos(self.yaw)
            self.y += self.v * dt * math.sin(self.yaw)
            self.yaw += self.w * dt
            if self.clutch_engaged and not self.e_stop:
                for j, t in self.target.items():
                    step = 2.0 * dt
                    self.joint[j] += max(-step, min(step, t - self.joint[j]))
            odom = Odometry()
            odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
            odom.header.stamp = self.node.get_clock().now().to_msg()
            odom.pose.pose.position.x, odom.pose.pose.position.y = self.x, self.y
            odom.pose.pose.orientation.z = math.sin(self.yaw / 2)
            odom.pose.pose.orientation.w = math.cos(self.yaw / 2)
            odom.twist.twist.linear.x, odom.twist.twist.angular.z = self.v, self.w
            js = JointState()
            js.header.stamp = odom.header.stamp
            js.name = list(JOINTS)
            js.position = [math.nan if (not self.clutch_engaged and j != 'wrist_pitch_joint')
                           else self.joint[j] for j in JOINTS]
        self.odom_pub.publish(odom)
        self.js_pub.publish(js)
        self.source_pub.publish(String(data=src))
        if self.attached_pub is not None and now - self._attached_t >= ATTACHED_REPUBLISH_S:
            self._attached_t = now      # as the arm driver: republished every second
            self.attached_pub.publish(Bool(data=self.magnet))

    # -- test helpers --------------------------------------------------------------------------
    def nonzero_after(self, t_monotonic: float) -> list[tuple[float, float, float]]:
        with self.lock:
            return [c for c in self.cmd_log if c[0] > t_monotonic and (c[1] or c[2])]

    def last_cmd(self) -> tuple[float, float]:
        with self.lock:
            return self.cmd_log[-1][1:] if self.cmd_log else (0.0, 0.0)


def start(probe):
    """Start a trial; the node refuses until it has heard /odom and /arm/clutch/engaged, and
    while the base is held by teleop (the stand-in's source update may still be in flight)."""
    replies = []

    def accepted():
        replies.append(probe.call('/door_opening/start', Trigger, timeout_s=10))
        msg = replies[-1].message
        return replies[-1].success or ('not ready' not in msg and 'held by' not in msg)
    wait_until(accepted, 10.0, 'door_opener ready to start', poll_s=0.1)
    assert replies[-1].success, replies[-1].message
    return replies[-1]
