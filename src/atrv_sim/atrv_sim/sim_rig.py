"""The simulated robot as the drivers see it: the MuJoCo world behind the real wire protocols.

`SimRig` owns one `World`, steps it at 1 kHz paced to wall-clock time (`RealTimeLoop`) and
composes the device emulators on pseudo-terminals at `<device_dir>/<name>`: an rFLEX controller
driving the base plant and, given an `ArmBusConfig`, PowerCube modules over SLCAN driving the arm
motors and a StandardFirmata board moving the clutch pins and the magnet, wired as the arm
driver's params say (atrv_sim.arm_wiring). ROS-free: the sim_world node maps parameters, topics
and services onto it; the benchmark runs it bare.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from atrv_common.config_files import config_file_parameter
from atrv_common.params import ParameterError, ParamSpec
from atrv_common.profiles import ObjectProfile, RobotGeometry, load_object, load_robot_geometry
from atrv_sim.arm_wiring import (
    ARM_DEVICE_PARAM_SPECS,
    WIRING_PARAM_SPECS,
    ArmWiring,
    wiring_from_params,
)
from atrv_sim.firmata_emulator import FirmataEmulator
from atrv_sim.powercube_emulator import (
    PowerCubeEmulator,
    PowerCubeEmulatorConfig,
    PowerCubeModuleConfig,
)
from atrv_sim.pty_device import PtyDevice
from atrv_sim.rflex_emulator import (
    RFLEX_BRAKE_PARAM_SPECS,
    RflexEmulator,
    RflexEmulatorConfig,
    rflex_brake_config,
)
from atrv_sim.slcan_adapter import SlcanAdapter
from atrv_sim.world import (
    ARM_JOINTS,
    CLUTCHED_JOINTS,
    PhysicsConfig,
    RealTimeLoop,
    StartPose,
    World,
    grasp_start_pose,
)


@dataclass(frozen=True)
class ArmBusConfig:
    """The emulated PowerCube modules and Firmata board: wired as the driver is configured, with
    the modules' own limits (one value per joint of `wiring.joint_names`)."""

    wiring: ArmWiring
    max_vel_radps: tuple[float, ...] = (1.0, 1.2, 1.2)
    max_acc_radps2: tuple[float, ...] = (2.0, 2.5, 2.5)
    min_pos_rad: tuple[float, ...] = (-3.0, -3.0, -2.1)
    max_pos_rad: tuple[float, ...] = (3.0, 3.0, 2.1)
    homing_vel_radps: float = 0.6
    homed_at_start: bool = False
    firmata_boot_s: float = 2.0
    module_watchdog_timeout_s: float = 0.25


@dataclass(frozen=True)
class SimRigConfig:
    robot: RobotGeometry
    obj: ObjectProfile
    arm: ArmBusConfig | None = None     # None: the rFLEX controller only, no arm devices
    device_dir: str = '/tmp/atrv_sim/default'
    rflex_device_name: str = 'rflex'
    can_device_name: str = 'can0'
    firmata_device_name: str = 'firmata'
    real_time_rate: float = 1.0
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    start: StartPose | None = None
    door_opening: float = 0.0
    rflex: RflexEmulatorConfig = field(default_factory=RflexEmulatorConfig)
    garbage_bytes: int = 64
    with_emulators: bool = True


class SimRig:
    """World + emulators + pacing. Not started until `start()`; `close()` is safe twice."""

    def __init__(self, config: SimRigConfig) -> None:
        self.config = config
        self.world = World(config.robot, config.obj, config.physics, start=config.start,
                           door_opening=config.door_opening)
        self.loop = RealTimeLoop(self.world, rate=config.real_time_rate)
        self.rflex = self.cubes = self.board = self.adapter = None
        self.devices: list[PtyDevice] = []
        if config.with_emulators:
            self._make_emulators()

    def _make_emulators(self) -> None:
        cfg, arm = self.config, self.config.arm
        base_dir = Path(cfg.device_dir)
        base_dir.mkdir(parents=True, exist_ok=True)
        self.rflex_dev = PtyDevice(base_dir / cfg.rflex_device_name)
        self.devices = [self.rflex_dev]
        self.rflex = RflexEmulator(self.rflex_dev, self.world.base, cfg.rflex)
        if arm is None:
            return
        wiring = arm.wiring
        self.can_dev = PtyDevice(base_dir / cfg.can_device_name)
        self.firmata_dev = PtyDevice(base_dir / cfg.firmata_device_name)
        self.devices += [self.can_dev, self.firmata_dev]
        self.adapter = SlcanAdapter(self.can_dev)
        start = self._start_angles()
        modules = tuple(PowerCubeModuleConfig(
            module_id=wiring.module_ids[i], joint=name, min_pos_rad=arm.min_pos_rad[i],
            max_pos_rad=arm.max_pos_rad[i], max_vel_radps=arm.max_vel_radps[i],
            max_acc_radps2=arm.max_acc_radps2[i], start_angle_rad=start[name],
            serial_no=20000 + i, homing_vel_radps=arm.homing_vel_radps,
            homed_at_start=arm.homed_at_start,
            watchdog_timeout_s=arm.module_watchdog_timeout_s)
            for i, name in enumerate(wiring.joint_names))
        self.cubes = PowerCubeEmulator(self.adapter, self.world.arm,
                                       PowerCubeEmulatorConfig(modules,
                                                               bitrate=wiring.can_bitrate))
        self.board = FirmataEmulator(self.firmata_dev, self.world.arm,
                                     wiring.firmata_config(arm.firmata_boot_s))

    def _start_angles(self) -> dict[str, float]:
        """Motor angles at power-on = the start pose's joint angles (no jump at start)."""
        return {j: self.world.arm.joint_angle_rad(j) for j in self.config.arm.wiring.joint_names}

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        self.loop.start()
        if self.rflex is not None:
            self.rflex.start()
        if self.cubes is not None:
            self.adapter.start()
            self.cubes.start()
            self.board.start()

    def close(self) -> None:
        self.loop.stop()
        for part in (self.board, self.cubes, self.adapter, self.rflex):
            if part is not None:
                part.stop()
        for dev in self.devices:
            dev.close()
        self.devices = []

    # -- operations -------------------------------------------------------------------------
    def reset(self) -> None:
        """Robot back to its start pose, object shut (or at its start opening), faults cleared.

        The PowerCube modules keep their own motor state; they are put back at the start angles
        too (under the emulator's lock), so the motor side and the joints agree after a reset."""
        with self.loop.lock:
            self.world.arm.stuck_pins = set()
            self.world.arm.magnet_weak = False
            self.world.reset()
            if self.cubes is not None:
                start = self._start_angles()
                with self.cubes._lock:   # no public API for this; see the report
                    for module in self.cubes.modules.values():
                        angle = start[module.cfg.joint]
                        module.pos = module.target = angle
                        module.vel = 0.0
                        if hasattr(module, 'mode'):
                            module.mode = 'idle'
                for joint, angle in start.items():
                    self.world.arm.drive_motor(joint, angle)
        self.world.emit('reset', 'world back to its start pose')

    def rflex_garbage(self) -> int:
        n = self.config.garbage_bytes
        self.rflex.inject_garbage(os.urandom(n))
        self.world.emit('fault', f'garbage rflex {n} bytes')
        return n

    def rflex_port(self, open_: bool) -> None:
        if open_:
            self.rflex.reopen_port()
        else:
            self.rflex.close_port()
        self.world.emit('fault', f"rflex port {'reopened' if open_ else 'closed'}")

    def rflex_joystick(self, held: bool) -> None:
        """Someone holds the joystick's override button, stick centred: the base stops and
        ignores the host."""
        self.rflex.set_joystick(held)
        self.world.emit('fault', f"rflex joystick {'held' if held else 'let go'}")

    def rflex_bumper(self, pressed: bool) -> None:
        """Hold the front bumper pressed (as if the base touched something), or let it go."""
        self.rflex.set_bumpers(1 if pressed else 0)
        self.world.emit('fault', f"rflex bumper {'pressed' if pressed else 'released'}")

    def rflex_drop_replies(self, drop: bool) -> None:
        self.rflex.set_drop_replies(drop)
        self.world.emit('fault', f"rflex replies {'dropped' if drop else 'restored'}")

    def can_garbage(self) -> int:
        n = self.cubes.inject_garbage()
        self.world.emit('fault', f'garbage can {n} bytes')
        return n

    def can_port(self, open_: bool) -> None:
        if open_:
            self.adapter.plug_in()
        else:
            self.adapter.unplug()
        self.world.emit('fault', f"can adapter {'plugged in' if open_ else 'unplugged'}")

    def firmata_reset(self) -> None:
        """The Firmata board resets by itself (a brown-out): outputs off until it is set up."""
        self.board.reset()
        self.world.emit('fault', 'firmata board reset')

    def firmata_garbage(self) -> int:
        n = self.board.inject_garbage()
        self.world.emit('fault', f'garbage firmata {n} bytes')
        return n

    def stuck_pin(self, stuck: bool) -> None:
        self.world.arm.stuck_pins = set(self.world.arm.clutched) if stuck else set()
        self.world.emit('fault', f'stuck_pin {stuck}')

    def silent_module(self, joint: str, silent: bool) -> int:
        module_id = self.cubes.module_for_joint(joint)
        self.cubes.set_silent(module_id, silent)
        self.world.emit('fault', f'silent_module {joint} {silent}')
        return module_id

    def weak_magnet(self, weak: bool) -> None:
        self.world.arm.magnet_weak = weak
        self.world.emit('fault', f'weak_magnet {weak}')

    def push_joint(self, joint: str, angle_rad: float) -> None:
        self.world.arm.push_joint(joint, None if math.isnan(angle_rad) else angle_rad)


# ---------------------------------------------------------------------------------------------
# Parameters of the sim_world node (validated without ROS; see config/sim.yaml)

PARAM_SPECS = [
    ParamSpec('device_dir', 'string', '/tmp/atrv_sim/default', 'where the device links go'),
    ParamSpec('rflex_device_name', 'string', 'rflex', 'rFLEX pty link name in device_dir'),
    ParamSpec('can_device_name', 'string', 'can0', 'SLCAN pty link name in device_dir'),
    ParamSpec('firmata_device_name', 'string', 'firmata', 'Firmata pty link name'),
    ParamSpec('robot_file', 'string', '', 'robot.yaml path ("" = atrv_bringup\'s)'),
    *WIRING_PARAM_SPECS,
    ParamSpec('doors_file', 'string', '', 'doors.yaml path ("" = atrv_bringup\'s)'),
    ParamSpec('object', 'string', 'human', 'profile of doors.yaml to build'),
    ParamSpec('start_mode', 'string', 'grasp', 'grasp: the paper start pose (theta3, gamma) '
              'with the magnet on the plate; pose: base at start_x/y/yaw, arm at 0',
              choices=('grasp', 'pose')),
    ParamSpec('start_theta3_rad', 'double', 0.0, "grasp start: theta3(0), the paper's "
              '(a left-hinged door is mirrored by the world, angles too)', min=-math.pi,
              max=math.pi),
    ParamSpec('start_gamma_rad', 'double', 0.0, "grasp start: path angle gamma, the paper's "
              '(mirrored like start_theta3_rad)', min=-math.pi, max=math.pi),
    ParamSpec('start_x_m', 'double', 0.4, 'pose start: base_link x in the door frame',
              min=-20.0, max=20.0),
    ParamSpec('start_y_m', 'double', 1.6, 'pose start: base_link y in the door frame',
              min=-20.0, max=20.0),
    ParamSpec('start_yaw_rad', 'double', math.pi / 2, 'pose start: base_link yaw',
              min=-2 * math.pi, max=2 * math.pi),
    ParamSpec('door_opening', 'double', 0.0, 'initial door angle (rad) or drawer travel (m)',
              min=0.0, max=math.pi),
    ParamSpec('timestep_s', 'double', 0.001, 'physics step', min=0.0002, max=0.005),
    ParamSpec('real_time_rate', 'double', 1.0, 'sim seconds per wall second', min=0.1,
              max=10.0),
    ParamSpec('breakaway_force_n', 'double', 150.0, 'magnet pull-off force', min=1.0),
    ParamSpec('breakaway_torque_nm', 'double', 50.0, 'magnet pull-off torque', min=0.1),
    ParamSpec('weak_magnet_factor', 'double', 0.1, 'strength while weak_magnet is on',
              min=0.0, max=1.0),
    ParamSpec('pin_travel_s', 'double', 0.08, 'clutch pin travel time', min=0.001, max=2.0),
    ParamSpec('lock_tolerance_rad', 'double', math.radians(1.0), 'pin enters within',
              min=0.0, max=0.5),
    ParamSpec('ground_truth_rate_hz', 'double', 50.0, '/sim/ground_truth rate', min=1.0,
              max=500.0),
    ParamSpec('diagnostics_period_s', 'double', 1.0, '/diagnostics period', min=0.05,
              max=10.0),
    # rFLEX controller
    ParamSpec('distance_units_per_m', 'double', 143214.0, 'rFLEX units per metre', min=1.0),
    ParamSpec('angle_units_per_rad', 'double', 37781.0, 'rFLEX units per radian', min=1.0),
    ParamSpec('command_timeout_s', 'double', 0.5, "rFLEX controller's own failsafe",
              min=0.05, max=10.0),
    ParamSpec('battery_volts', 'double', 26.4, 'battery voltage reported', min=0.0, max=60.0),
    ParamSpec('brake_on_at_start', 'bool', True, 'brake engaged at power-up'),
    ParamSpec('stuff_replies', 'bool', True, 'byte-stuff the packets the controller sends'),
    *RFLEX_BRAKE_PARAM_SPECS,
    ParamSpec('garbage_bytes', 'int', 64, 'bytes per /sim/fault/rflex_garbage', min=1,
              max=4096),
    # wheel odometry of the skid-steer base
    ParamSpec('wheel_slip_fraction', 'double', 0.0,
              'wheel encoders over-read the distance travelled by this fraction',
              min=-0.5, max=0.5),
    ParamSpec('yaw_slip_fraction', 'double', 0.0,
              'wheel encoders over-read the turn by this fraction (skid-steer tyres scrub)',
              min=-0.5, max=1.0),
    ParamSpec('encoder_noise_m_per_sqrt_m', 'double', 0.0,
              'distance noise, 1 sigma after 1 m of travel', min=0.0, max=0.1),
    ParamSpec('encoder_noise_rad_per_sqrt_rad', 'double', 0.0,
              'bearing noise, 1 sigma after 1 rad of turn', min=0.0, max=0.2),
    ParamSpec('odometry_noise_seed', 'int', 1, 'seed of the encoder noise', min=0,
              max=2**31 - 1),
    # PowerCube modules (their own limits; ids, bit rate and pins: driver_params_file)
    ParamSpec('max_vel_radps', 'double_array', list(ArmBusConfig.max_vel_radps), 'MaxVel'),
    ParamSpec('max_acc_radps2', 'double_array', list(ArmBusConfig.max_acc_radps2), 'MaxAcc'),
    ParamSpec('min_pos_rad', 'double_array', list(ArmBusConfig.min_pos_rad), 'soft limit'),
    ParamSpec('max_pos_rad', 'double_array', list(ArmBusConfig.max_pos_rad), 'soft limit'),
    ParamSpec('homing_vel_radps', 'double', 0.6, 'homing speed', min=0.01),
    ParamSpec('homed_at_start', 'bool', False, 'modules report homed at power-on'),
    *ARM_DEVICE_PARAM_SPECS,
]


def rig_config_from_params(p: dict, argv: Sequence[str] = ()) -> SimRigConfig:
    """Validated parameters (+ the node's command line, for its params files) -> SimRigConfig;
    raises ParameterError naming the parameter."""
    try:
        robot = load_robot_geometry(
            config_file_parameter('robot_file', p['robot_file'], 'robot.yaml'))
    except ValueError as exc:
        raise ParameterError('robot_file', str(exc)) from exc
    try:
        obj = load_object(p['object'],
                          config_file_parameter('doors_file', p['doors_file'], 'doors.yaml'))
    except ValueError as exc:
        raise ParameterError('object', str(exc)) from exc
    wiring = wiring_from_params(p, argv)
    if set(wiring.joint_names) != set(ARM_JOINTS) \
            or set(wiring.clutched_joints) != set(CLUTCHED_JOINTS):
        raise ParameterError('driver_params_file', f'the world has the joints {ARM_JOINTS}, '
                             f'clutched {CLUTCHED_JOINTS}; the driver names {wiring.joint_names}'
                             f', clutched {wiring.clutched_joints}')
    n = len(wiring.joint_names)
    for key in ('max_vel_radps', 'max_acc_radps2', 'min_pos_rad', 'max_pos_rad'):
        if len(p[key]) != n:
            raise ParameterError(key, f'needs one value per joint ({n})')
    if p['silent_module_joint'] not in wiring.joint_names:
        raise ParameterError('silent_module_joint', 'not one of the driver\'s joint_names')
    physics = dataclasses.replace(
        PhysicsConfig(), timestep_s=p['timestep_s'], breakaway_force_n=p['breakaway_force_n'],
        breakaway_torque_nm=p['breakaway_torque_nm'],
        weak_magnet_factor=p['weak_magnet_factor'], pin_travel_s=p['pin_travel_s'],
        lock_tolerance_rad=p['lock_tolerance_rad'],
        wheel_slip_fraction=p['wheel_slip_fraction'], yaw_slip_fraction=p['yaw_slip_fraction'],
        encoder_noise_m_per_sqrt_m=p['encoder_noise_m_per_sqrt_m'],
        encoder_noise_rad_per_sqrt_rad=p['encoder_noise_rad_per_sqrt_rad'],
        odometry_noise_seed=p['odometry_noise_seed'])
    if p['start_mode'] == 'grasp':
        start = grasp_start_pose(robot, obj, p['start_theta3_rad'], p['start_gamma_rad'])
    else:
        start = StartPose(p['start_x_m'], p['start_y_m'], p['start_yaw_rad'])
    arm = ArmBusConfig(
        wiring=wiring, max_vel_radps=tuple(p['max_vel_radps']),
        max_acc_radps2=tuple(p['max_acc_radps2']), min_pos_rad=tuple(p['min_pos_rad']),
        max_pos_rad=tuple(p['max_pos_rad']), homing_vel_radps=p['homing_vel_radps'],
        homed_at_start=p['homed_at_start'], firmata_boot_s=p['firmata_boot_s'],
        module_watchdog_timeout_s=p['module_watchdog_timeout_s'])
    rflex = RflexEmulatorConfig(
        distance_units_per_m=p['distance_units_per_m'],
        angle_units_per_rad=p['angle_units_per_rad'], command_timeout_s=p['command_timeout_s'],
        battery_volts=p['battery_volts'], brake_on_at_start=p['brake_on_at_start'],
        stuff_replies=p['stuff_replies'], **rflex_brake_config(p))
    return SimRigConfig(
        robot=robot, obj=obj, arm=arm, device_dir=p['device_dir'],
        rflex_device_name=p['rflex_device_name'], can_device_name=p['can_device_name'],
        firmata_device_name=p['firmata_device_name'], real_time_rate=p['real_time_rate'],
        physics=physics, start=start, door_opening=p['door_opening'], rflex=rflex,
        garbage_bytes=p['garbage_bytes'])
