"""rflex_emulator node: an RflexEmulator on a pty, driving a KinematicBase it steps itself.

Device: `<device_dir>/<device_name>` (a symlink to the pty slave the driver opens).
Publishes /sim/ground_truth (JointState base_x, base_y, base_yaw), /sim/events, /diagnostics
(the emulator's counters) and /sim/rflex/setpoint: every move command pair the emulator
received, as a JointState with names (translation, rotation), velocity (m/s, rad/s) and the
receive time in the stamp, so tests can check from ROS what actually reached the "hardware".
Fault services: /sim/fault/rflex_garbage (Trigger), /sim/fault/rflex_port,
/sim/fault/rflex_drop_replies, /sim/fault/rflex_joystick (SetBool; the override button held,
stick centred) and /sim/fault/rflex_bumper (SetBool; the front bumper held pressed).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from atrv_common import diagnostics
from atrv_common.node_main import run_node
from atrv_common.params import ParamSpec
from atrv_common.ros_params import declare_params
from atrv_sim.plant import KinematicBase
from atrv_sim.pty_device import PtyDevice
from atrv_sim.rflex_emulator import (
    RFLEX_BRAKE_PARAM_SPECS,
    RflexEmulator,
    RflexEmulatorConfig,
    rflex_brake_config,
)

SPECS = (
    ParamSpec('device_dir', 'string', '/tmp/atrv_sim/default', 'directory of the device links'),
    ParamSpec('device_name', 'string', 'rflex', 'name of the rFLEX device link in device_dir'),
    ParamSpec('distance_units_per_m', 'double', 143214.0, 'rFLEX units per metre',
              min=1.0, max=1e7),
    ParamSpec('angle_units_per_rad', 'double', 37781.0, 'rFLEX units per radian',
              min=1.0, max=1e7),
    ParamSpec('command_timeout_s', 'double', 0.5,
              "the controller's own failsafe: stop when move commands cease this long",
              min=0.05, max=10.0),
    ParamSpec('battery_volts', 'double', 26.4, 'battery voltage reported', min=0.0, max=60.0),
    ParamSpec('brake_on_at_start', 'bool', True, 'brake engaged at power-up'),
    ParamSpec('stuff_replies', 'bool', True, 'byte-stuff the packets the controller sends'),
    *RFLEX_BRAKE_PARAM_SPECS,
    ParamSpec('plant_rate_hz', 'double', 200.0, 'kinematic base step rate', min=10.0,
              max=2000.0),
    ParamSpec('ground_truth_rate_hz', 'double', 20.0, '/sim/ground_truth rate', min=1.0,
              max=200.0),
    ParamSpec('garbage_bytes', 'int', 64, 'bytes per /sim/fault/rflex_garbage call', min=1,
              max=4096),
    ParamSpec('diagnostics_period_s', 'double', 1.0, '/diagnostics period', min=0.05,
              max=10.0),
)


class RflexEmulatorNode(Node):
    def __init__(self) -> None:
        super().__init__('rflex_emulator')
        p = declare_params(self, SPECS)
        self.params = p
        self.plant = KinematicBase()
        self.device = PtyDevice(Path(p['device_dir']) / p['device_name'])
        config = RflexEmulatorConfig(
            distance_units_per_m=p['distance_units_per_m'],
            angle_units_per_rad=p['angle_units_per_rad'],
            command_timeout_s=p['command_timeout_s'], battery_volts=p['battery_volts'],
            brake_on_at_start=p['brake_on_at_start'], stuff_replies=p['stuff_replies'],
            **rflex_brake_config(p))
        self._setpoint_pub = self.create_publisher(JointState, '/sim/rflex/setpoint', 50)
        self._truth_pub = self.create_publisher(JointState, '/sim/ground_truth', 10)
        self._events_pub = self.create_publisher(String, '/sim/events', 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.emulator = RflexEmulator(self.device, self.plant, config,
                                      on_command=self._on_command)
        self.create_service(Trigger, '/sim/fault/rflex_garbage', self._garbage)
        self.create_service(SetBool, '/sim/fault/rflex_port', self._port)
        self.create_service(SetBool, '/sim/fault/rflex_drop_replies', self._drop)
        self.create_service(SetBool, '/sim/fault/rflex_joystick', self._joystick)
        self.create_service(SetBool, '/sim/fault/rflex_bumper', self._bumper)
        self.create_timer(1.0 / p['ground_truth_rate_hz'], self._publish_truth)
        self.create_timer(p['diagnostics_period_s'], self._publish_diagnostics)
        self._stop = threading.Event()
        self._plant_thread = threading.Thread(target=self._step_plant, daemon=True)
        self.emulator.start()
        self._plant_thread.start()
        self.get_logger().info(f'rFLEX emulator on {self.device.link_path} '
                               f'({self.device.slave_name})')

    def _step_plant(self) -> None:
        period = 1.0 / self.params['plant_rate_hz']
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            self.plant.step(now - last)
            last = now

    def close(self) -> None:
        self._stop.set()
        self._plant_thread.join(timeout=2.0)
        self.emulator.stop()
        self.device.close()

    def _on_command(self, _t: float, v_mps: float, w_radps: float) -> None:
        msg = JointState(name=['translation', 'rotation'], velocity=[v_mps, w_radps])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._setpoint_pub.publish(msg)

    def _event(self, text: str) -> None:
        self._events_pub.publish(String(data=text))
        self.get_logger().info(text)

    def _garbage(self, _req, resp):
        n = self.params['garbage_bytes']
        self.emulator.inject_garbage(os.urandom(n))
        self._event(f'fault: garbage rflex {n} bytes')
        resp.success, resp.message = True, f'{n} random bytes sent'
        return resp

    def _port(self, req, resp):
        if req.data:
            self.emulator.reopen_port()
            self._event('fault: rflex port reopened')
        else:
            self.emulator.close_port()
            self._event('fault: rflex port closed')
        resp.success, resp.message = True, 'open' if req.data else 'closed'
        return resp

    def _joystick(self, req, resp):
        self.emulator.set_joystick(bool(req.data))
        self._event(f"fault: rflex joystick {'held' if req.data else 'let go'}")
        resp.success, resp.message = True, 'held' if req.data else 'let go'
        return resp

    def _bumper(self, req, resp):
        self.emulator.set_bumpers(1 if req.data else 0)
        self._event(f"fault: rflex bumper {'pressed' if req.data else 'released'}")
        resp.success, resp.message = True, 'pressed' if req.data else 'released'
        return resp

    def _drop(self, req, resp):
        self.emulator.set_drop_replies(bool(req.data))
        self._event(f"fault: rflex replies {'dropped' if req.data else 'restored'}")
        resp.success, resp.message = True, ''
        return resp

    def _publish_truth(self) -> None:
        plant = self.plant
        x, y, yaw = plant.x_m, plant.y_m, plant.bearing_rad
        msg = JointState(name=['base_x', 'base_y', 'base_yaw'], position=[x, y, yaw])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._truth_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        stats = self.emulator.snapshot()
        level = diagnostics.OK if stats['port_open'] else diagnostics.WARN
        st = diagnostics.status('rflex_emulator', 'rflex-emulator', level,
                                'port open' if stats['port_open'] else 'port closed', stats)
        self._diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [st]))


def main(args=None) -> int:
    return run_node(RflexEmulatorNode, name='rflex_emulator', stop=RflexEmulatorNode.close,
                    args=args)

