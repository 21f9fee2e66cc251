"""sim_world node: the MuJoCo world at 1 kHz behind rFLEX, PowerCube-over-SLCAN and Firmata.

ROS mapping only (the rig is atrv_sim.sim_rig): parameters -> SimRigConfig; /sim/ground_truth
(JointState: base_x, base_y, base_yaw in the door frame, the arm joints, door_hinge or
drawer_slide; positions and velocities), /sim/events (String `kind: detail`, from the physics
thread through a queue), /robot_description (the simulated robot's URDF, latched, as
robot_state_publisher publishes the robot's), /diagnostics (real-time factor, overruns, emulator
counters),
/sim/push_joint, /sim/reset and the fault services of CONTRACTS.md.
"""

from __future__ import annotations

import collections
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from atrv_common import diagnostics
from atrv_common.node_main import run_node
from atrv_common.ros_params import declare_params
from atrv_sim.sim_rig import PARAM_SPECS, SimRig, rig_config_from_params
from atrv_sim.world import BASE_JOINTS, simulated_robot_description


class SimWorldNode(Node):
    def __init__(self) -> None:
        super().__init__('sim_world')
        self.p = declare_params(self, PARAM_SPECS)
        self.rig = SimRig(rig_config_from_params(self.p, sys.argv))
        world = self.rig.world
        self._events: collections.deque = collections.deque(maxlen=1000)
        world.add_listener(self._events.append)
        self._names = [*BASE_JOINTS, *self.rig.config.arm.wiring.joint_names, world.object_joint]
        self._truth_pub = self.create_publisher(JointState, '/sim/ground_truth', 10)
        self._events_pub = self.create_publisher(String, '/sim/events', 50)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # what robot_state_publisher publishes on the robot: the URDF of the simulated robot
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self._description_pub = self.create_publisher(String, '/robot_description', latched)
        self._description_pub.publish(String(data=simulated_robot_description(
            self.rig.config.robot)))
        self.create_subscription(JointState, '/sim/push_joint', self._on_push, 10)
        triggers = {'/sim/reset': self._reset, '/sim/fault/rflex_garbage': self._rflex_garbage,
                    '/sim/fault/can_garbage': self._can_garbage,
                    '/sim/fault/firmata_garbage': self._firmata_garbage,
                    '/sim/fault/firmata_reset': self._firmata_reset}
        switches = {'/sim/fault/rflex_port': self.rig.rflex_port,
                    '/sim/fault/can_port': self.rig.can_port,
                    '/sim/fault/rflex_drop_replies': self.rig.rflex_drop_replies,
                    '/sim/fault/rflex_joystick': self.rig.rflex_joystick,
                    '/sim/fault/rflex_bumper': self.rig.rflex_bumper,
                    '/sim/fault/stuck_pin': self.rig.stuck_pin,
                    '/sim/fault/silent_module': self._silent_module,
                    '/sim/fault/weak_magnet': self.rig.weak_magnet}
        for name, handler in triggers.items():
            self.create_service(Trigger, name, self._trigger(handler))
        for name, handler in switches.items():
            self.create_service(SetBool, name, self._switch(handler))
        self.create_timer(1.0 / self.p['ground_truth_rate_hz'], self._publish_truth)
        self.create_timer(0.02, self._publish_events)
        self.create_timer(self.p['diagnostics_period_s'], self._publish_diagnostics)
        self.rig.start()
        cfg = self.rig.config
        self.get_logger().info(
            f"sim_world up: object {cfg.obj.name}, devices in {cfg.device_dir} "
            f"({cfg.rflex_device_name}, {cfg.can_device_name}, {cfg.firmata_device_name})")

    # -- services ---------------------------------------------------------------------------
    def _trigger(self, handler):
        def call(_request, response):
            try:
                result = handler()
                response.success, response.message = True, '' if result is None else str(result)
            except Exception as exc:  # noqa: BLE001 - a fault service must answer, not crash
                response.success, response.message = False, f'{type(exc).__name__}: {exc}'
            return response
        return call

    def _switch(self, handler):
        def call(request, response):
            try:
                handler(bool(request.data))
                response.success, response.message = True, f'{bool(request.data)}'
            except Exception as exc:  # noqa: BLE001
                response.success, response.message = False, f'{type(exc).__name__}: {exc}'
            return response
        return call

    def _reset(self) -> str:
        self.rig.reset()
        return 'reset'

    def _rflex_garbage(self) -> str:
        return f'{self.rig.rflex_garbage()} bytes'

    def _can_garbage(self) -> str:
        return f'{self.rig.can_garbage()} bytes'

    def _firmata_garbage(self) -> str:
        return f'{self.rig.firmata_garbage()} bytes'

    def _firmata_reset(self) -> str:
        self.rig.firmata_reset()
        return f'firmata board reset, booting {self.rig.board.config.boot_s:.1f} s'

    def _silent_module(self, silent: bool) -> None:
        self.rig.silent_module(self.p['silent_module_joint'], silent)

    def _on_push(self, msg: JointState) -> None:
        known = set(self.rig.world.arm.joint_names)
        for name, pos in zip(msg.name, msg.position):
            if name not in known:
                self.get_logger().warn(f'/sim/push_joint: unknown joint {name!r}')
                continue
            self.rig.push_joint(name, float(pos))

    # -- publishing -------------------------------------------------------------------------
    def _publish_truth(self) -> None:
        snap = self.rig.world.snapshot()
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'door'
        msg.name = self._names
        msg.position = [snap[n][0] for n in self._names]
        msg.velocity = [snap[n][1] for n in self._names]
        self._truth_pub.publish(msg)

    def _publish_events(self) -> None:
        while self._events:
            event = self._events.popleft()
            self._events_pub.publish(String(data=event.text()))
            self.get_logger().info(event.text())

    def _publish_diagnostics(self) -> None:
        loop, world = self.rig.loop, self.rig.world
        rtf = loop.sample_real_time_factor()
        values = {'real_time_factor': f'{rtf:.3f}', 'overruns': loop.overruns,
                  'physics_loop_gap_max_s': f'{loop.gaps.take():.3f}',
                  'sim_time_s': f'{world.time_s:.3f}', 'object': self.rig.config.obj.name,
                  'grasp_attached': world.arm.grasp_attached()}
        if self.rig.rflex is not None:
            values.update({f'rflex_{k}': v for k, v in self.rig.rflex.snapshot().items()})
            values['rflex_loop_gap_max_s'] = f'{self.rig.rflex.loop_gaps.take():.3f}'
            values.update({f'can_{k}': v for k, v in self.rig.cubes.stats.items()})
            values.update({f'firmata_{k}': v for k, v in self.rig.board.stats.items()})
        level = diagnostics.OK if rtf > 0.9 or world.time_s < 1.0 else diagnostics.WARN
        st = diagnostics.status('sim_world', 'atrv-sim-mujoco', level,
                                f'RTF {rtf:.2f}', values)
        self._diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [st]))

    def close(self) -> None:
        self.rig.close()


def main(args=None) -> int:
    return run_node(SimWorldNode, name='sim_world', stop=SimWorldNode.close, args=args)


if __name__ == '__main__':
    main()
