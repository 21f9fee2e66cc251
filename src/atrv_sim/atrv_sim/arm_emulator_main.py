"""arm_emulator node: PowerCube modules over SLCAN and a Firmata board on a KinematicArm.

It owns the kinematic plant and steps it; the emulators only talk to it through the ArmPlant
interface. Publishes the true joint angles on /sim/ground_truth, accepts /sim/push_joint
(hold free joints; NaN releases) and offers the CAN/Firmata fault services of CONTRACTS.md,
plus /sim/fault/weak_magnet (the magnet holds nothing while on) and /sim/fault/can_port (false
unplugs the USB-CAN adapter, true plugs a fresh one in). Joints, module ids, bit rate and pins are
the arm driver's (atrv_sim.arm_wiring); the parameters here are the modules' own.
"""

from __future__ import annotations

import math
import sys
import threading
from pathlib import Path

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from atrv_common.node_main import run_node
from atrv_common.params import ParameterError, ParamSpec
from atrv_common.ros_params import declare_params
from atrv_sim.arm_wiring import ARM_DEVICE_PARAM_SPECS, WIRING_PARAM_SPECS, wiring_from_params
from atrv_sim.firmata_emulator import FirmataEmulator
from atrv_sim.plant import KinematicArm
from atrv_sim.powercube_emulator import (
    PowerCubeEmulator,
    PowerCubeEmulatorConfig,
    PowerCubeModuleConfig,
)
from atrv_sim.pty_device import PtyDevice
from atrv_sim.slcan_adapter import SlcanAdapter

PARAM_SPECS = [
    ParamSpec('device_dir', 'string', '/tmp/atrv_sim/default', 'where the device links go'),
    ParamSpec('can_device_name', 'string', 'can0', 'SLCAN pty link name in device_dir'),
    ParamSpec('firmata_device_name', 'string', 'firmata', 'Firmata pty link name'),
    *WIRING_PARAM_SPECS,
    ParamSpec('start_angles_rad', 'double_array', [0.15, -0.1, 0.05],
              'motor angles at power-on (homing drives them to 0)'),
    ParamSpec('max_vel_radps', 'double_array', [1.0, 1.2, 1.2], 'module MaxVel'),
    ParamSpec('max_acc_radps2', 'double_array', [2.0, 2.5, 2.5], 'module MaxAcc'),
    ParamSpec('min_pos_rad', 'double_array', [-3.0, -3.0, -2.1], 'module soft limit'),
    ParamSpec('max_pos_rad', 'double_array', [3.0, 3.0, 2.1], 'module soft limit'),
    ParamSpec('homing_vel_radps', 'double', 0.6, 'homing speed', min=0.01),
    ParamSpec('pin_travel_s', 'double', 0.08, 'pin travel time', min=0.001),
    ParamSpec('lock_tolerance_rad', 'double', math.radians(1.0), 'pin enters within', min=0.0),
    ParamSpec('spring_time_constant_s', 'double', 0.3, 'torsion spring return lag', min=0.01),
    ParamSpec('step_rate_hz', 'double', 200.0, 'plant step rate', min=10.0, max=2000.0),
    ParamSpec('ground_truth_rate_hz', 'double', 50.0, '/sim/ground_truth rate', min=1.0),
    *ARM_DEVICE_PARAM_SPECS,
]


PER_JOINT = ('start_angles_rad', 'max_vel_radps', 'max_acc_radps2', 'min_pos_rad', 'max_pos_rad')


def check_per_joint(p: dict, joint_names: list[str]) -> None:
    """The modules' own per-joint values match the driver's joints (ParameterError if not)."""
    for key in PER_JOINT:
        if len(p[key]) != len(joint_names):
            raise ParameterError(key, f'needs one value per joint ({len(joint_names)})')
    if p['silent_module_joint'] not in joint_names:
        raise ParameterError('silent_module_joint', "not one of the driver's joint_names")


class ArmEmulatorNode(Node):
    def __init__(self) -> None:
        super().__init__('arm_emulator')
        p = declare_params(self, PARAM_SPECS)
        self.p = p
        wiring = wiring_from_params(p, sys.argv)
        names = list(wiring.joint_names)
        check_per_joint(p, names)
        device_dir = Path(p['device_dir'])
        self.plant = KinematicArm(names, pin_travel_s=p['pin_travel_s'],
                                  lock_tolerance_rad=p['lock_tolerance_rad'],
                                  spring_time_constant_s=p['spring_time_constant_s'],
                                  clutched_joints=list(wiring.clutched_joints))
        self.can_dev = PtyDevice(device_dir / p['can_device_name'])
        self.firmata_dev = PtyDevice(device_dir / p['firmata_device_name'])
        self.adapter = SlcanAdapter(self.can_dev)
        modules = tuple(PowerCubeModuleConfig(
            module_id=wiring.module_ids[i], joint=name, min_pos_rad=p['min_pos_rad'][i],
            max_pos_rad=p['max_pos_rad'][i], max_vel_radps=p['max_vel_radps'][i],
            max_acc_radps2=p['max_acc_radps2'][i], start_angle_rad=p['start_angles_rad'][i],
            serial_no=20000 + i, homing_vel_radps=p['homing_vel_radps'],
            watchdog_timeout_s=p['module_watchdog_timeout_s'])
            for i, name in enumerate(names))
        self.cubes = PowerCubeEmulator(self.adapter, self.plant,
                                       PowerCubeEmulatorConfig(modules,
                                                               bitrate=wiring.can_bitrate))
        self.board = FirmataEmulator(self.firmata_dev, self.plant,
                                     wiring.firmata_config(p['firmata_boot_s']))
        # settle the plant at the modules' power-on angles before anyone looks
        self.plant.step(0.0)
        self.truth_pub = self.create_publisher(JointState, '/sim/ground_truth', 10)
        self.events_pub = self.create_publisher(String, '/sim/events', 10)
        self.create_subscription(JointState, '/sim/push_joint', self._on_push, 10)
        self.create_service(Trigger, '/sim/fault/can_garbage', self._can_garbage)
        self.create_service(Trigger, '/sim/fault/firmata_garbage', self._firmata_garbage)
        self.create_service(Trigger, '/sim/fault/firmata_reset', self._firmata_reset)
        self.create_service(SetBool, '/sim/fault/can_port', self._can_port)
        self.create_service(SetBool, '/sim/fault/stuck_pin', self._stuck_pin)
        self.create_service(SetBool, '/sim/fault/silent_module', self._silent_module)
        self.create_service(SetBool, '/sim/fault/weak_magnet', self._weak_magnet)
        self.create_timer(1.0 / p['ground_truth_rate_hz'], self._publish_truth)
        self._stop = threading.Event()
        self._step_thread = threading.Thread(target=self._step_loop, daemon=True)
        self.adapter.start()
        self.cubes.start()
        self.board.start()
        self._step_thread.start()
        self.get_logger().info(f'arm emulator up: CAN {self.can_dev.link_path} -> '
                               f'{self.can_dev.slave_name}, Firmata {self.firmata_dev.link_path}')

    def _step_loop(self) -> None:
        dt = 1.0 / self.p['step_rate_hz']
        while not self._stop.wait(dt):
            self.plant.step(dt)

    def _event(self, text: str) -> None:
        self.events_pub.publish(String(data=text))
        self.get_logger().info(text)

    def _publish_truth(self) -> None:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(self.plant.joint_names)
        msg.position = [self.plant.joint_angle_rad(j) for j in msg.name]
        self.truth_pub.publish(msg)

    def _on_push(self, msg: JointState) -> None:
        for name, pos in zip(msg.name, msg.position):
            if name not in self.plant.joint_names:
                self.get_logger().warn(f'/sim/push_joint: unknown joint {name!r}')
                continue
            self.plant.push_joint(name, None if math.isnan(pos) else float(pos))

    def _can_garbage(self, request, response):
        n = self.cubes.inject_garbage()
        response.success, response.message = True, f'{n} bytes'
        self._event(f'fault: garbage can {n} bytes')
        return response

    def _can_port(self, request, response):
        if request.data:
            self.adapter.plug_in()
        else:
            self.adapter.unplug()
        state = 'plugged in' if request.data else 'unplugged'
        response.success, response.message = True, f'can adapter {state}'
        self._event(f'fault: can adapter {state}')
        return response

    def _firmata_garbage(self, request, response):
        n = self.board.inject_garbage()
        response.success, response.message = True, f'{n} bytes'
        self._event(f'fault: garbage firmata {n} bytes')
        return response

    def _firmata_reset(self, request, response):
        self.board.reset()
        response.success, response.message = True, 'firmata board reset'
        self._event('fault: firmata board reset')
        return response

    def _stuck_pin(self, request, response):
        self.plant.stuck_pins = set(self.plant.clutched) if request.data else set()
        response.success, response.message = True, f'stuck pins: {sorted(self.plant.stuck_pins)}'
        self._event(f'fault: stuck_pin {bool(request.data)}')
        return response

    def _weak_magnet(self, request, response):
        # No contact forces here: a weak magnet is one that holds nothing (the handle slips off
        # at once), so the grasp sensor reads no contact while the fault is on.
        self.plant.magnet_works = not request.data
        response.success, response.message = True, f'magnet holds: {self.plant.magnet_works}'
        self._event(f'fault: weak_magnet {bool(request.data)}')
        if request.data and self.plant.magnet_on:
            self._event('breakaway: weak magnet (kinematic arm)')
        return response

    def _silent_module(self, request, response):
        joint = self.p['silent_module_joint']
        try:
            module_id = self.cubes.module_for_joint(joint)
        except KeyError:
            response.success, response.message = False, f'no module for {joint!r}'
            return response
        self.cubes.set_silent(module_id, bool(request.data))
        response.success, response.message = True, f'module {module_id} silent={request.data}'
        self._event(f'fault: silent_module {joint} {bool(request.data)}')
        return response

    def close(self) -> None:
        self._stop.set()
        self._step_thread.join(timeout=1.0)
        self.board.stop()
        self.cubes.stop()
        self.adapter.stop()
        self.can_dev.close()
        self.firmata_dev.close()


def main(args=None) -> int:
    return run_node(ArmEmulatorNode, name='arm_emulator', stop=ArmEmulatorNode.close, args=args)

