"""The arm_driver's parameters (one block) and their mapping onto the core's configs; no ROS."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from atrv_common.params import ParameterError, ParamSpec
from clutch_arm_driver.arm_controller import ControllerConfig, JointConfig
from clutch_arm_driver.firmata_link import FirmataSetup
from clutch_arm_driver.powercube_bus import BusConfig

JOINTS = ['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint']

PARAM_SPECS: list[ParamSpec] = [
    ParamSpec('autostart', 'bool', False, 'configure and activate at start (no lifecycle CLI)'),
    # CAN
    ParamSpec('can_interface', 'string', 'socketcan', 'python-can interface',
              choices=('socketcan', 'slcan', 'virtual', 'pcan', 'kvaser', 'serial')),
    ParamSpec('can_channel', 'string', 'can0', 'python-can channel (slcan: the tty path)'),
    ParamSpec('can_bitrate', 'int', 500000, 'CAN bit rate [bit/s]',
              choices=(125000, 250000, 500000, 1000000)),
    ParamSpec('slcan_sleep_after_open_s', 'double', 2.0,
              'slcan only: settle time after opening the adapter', min=0.0, max=10.0),
    ParamSpec('can_reconnect_max_s', 'double', 1.0,
              'longest backoff between attempts to reopen a lost CAN interface',
              min=0.05, max=60.0),
    ParamSpec('reply_timeout_s', 'double', 0.02, 'ACK timeout per attempt', min=0.001, max=1.0),
    ParamSpec('request_retries', 'int', 2, 'extra attempts after a timeout', min=0, max=10),
    ParamSpec('poll_rate_hz', 'double', 100.0, 'module position/state poll rate',
              min=1.0, max=500.0),
    ParamSpec('state_word_every_n', 'int', 10, 'read the full state word every n-th poll',
              min=1, max=1000),
    ParamSpec('silent_after_failures', 'int', 3,
              'consecutive failed polls before a module is declared not responding',
              min=1, max=100),
    ParamSpec('bus_silent_timeout_s', 'double', 1.0,
              'every module silent this long: all are declared not responding',
              min=0.05, max=60.0),
    ParamSpec('discovery_timeout_s', 'double', 1.0,
              'configure asks a module that does not answer again for this long before it '
              'fails (a module still booting, a busy host)', min=0.05, max=30.0),
    ParamSpec('watchdog_period_s', 'double', 0.0,
              'module watchdog: > 0 enables it in every module at configure and refreshes it '
              'this often, so the modules stop when the driver dies; 0 = off (a module with '
              'the watchdog already enabled is then refused)', min=0.0, max=10.0),
    # joints
    ParamSpec('joint_names', 'string_array', JOINTS, 'URDF joint names, one per module'),
    ParamSpec('module_ids', 'int_array', [13, 12, 11], 'PowerCube module id per joint',
              min=1, max=31),
    ParamSpec('min_pos_rad', 'double_array', [-2.9, -2.9, -2.0], 'lower limit per joint'),
    ParamSpec('max_pos_rad', 'double_array', [2.9, 2.9, 2.0], 'upper limit per joint'),
    ParamSpec('max_vel_radps', 'double_array', [0.8, 0.8, 0.8], 'velocity limit per joint',
              min=0.0),
    ParamSpec('max_acc_radps2', 'double_array', [1.3, 1.3, 1.3],
              'acceleration limit per joint', min=0.0),
    ParamSpec('home_on_activate', 'bool', True, 'home modules without HOME_OK on activate'),
    ParamSpec('homing_timeout_s', 'double', 15.0, 'homing must finish within', min=0.1,
              max=120.0),
    ParamSpec('encoder_sees_joint_when_free', 'bool', False,
              'false: the encoder is motor-side, positions are NaN while compliant'),
    # clutches and I/O bridge
    ParamSpec('clutched_joints', 'string_array', ['base_yaw_joint', 'wrist_yaw_joint'],
              'joints with a solenoid pin clutch'),
    ParamSpec('solenoid_pins', 'int_array', [8, 9], 'Firmata output pin per clutched joint',
              min=0, max=127),
    ParamSpec('lock_sensor_pins', 'int_array', [2, 3], 'Firmata input pin per clutched joint',
              min=0, max=127),
    ParamSpec('magnet_pin', 'int', 10, 'Firmata output pin of the electromagnet', min=0,
              max=127),
    ParamSpec('grasp_sensor_pin', 'int', 4,
              'Firmata input of the grasp-contact sensor on the magnet face (HIGH = plate held); '
              '-1 = no sensor: attachment cannot be confirmed', min=-1, max=127),
    ParamSpec('grasp_confirm_timeout_s', 'double', 0.5,
              'set_attached(true) fails unless the sensor reports contact within', min=0.01,
              max=10.0),
    ParamSpec('firmata_port', 'string', '/dev/ttyACM0', 'serial port of the I/O bridge'),
    ParamSpec('firmata_baudrate', 'int', 57600, 'I/O bridge baud rate', min=1200),
    ParamSpec('firmata_boot_timeout_s', 'double', 5.0,
              'after opening the port, wait this long for the board\'s firmware report (an '
              'Arduino resets on open and boots for 1-3 s)', min=0.1, max=60.0),
    ParamSpec('firmata_setup_attempts', 'int', 3,
              'pin set-ups sent before giving up on pins the board does not confirm',
              min=1, max=20),
    ParamSpec('firmata_confirm_timeout_s', 'double', 0.5,
              'per set-up: every input pin reported and every pin mode confirmed within',
              min=0.05, max=10.0),
    ParamSpec('pin_confirm_timeout_s', 'double', 1.0, 'pins must retract within',
              min=0.01, max=10.0),
    ParamSpec('reengage_timeout_s', 'double', 2.0, 'pins must lock within', min=0.01,
              max=30.0),
    ParamSpec('lock_tolerance_rad', 'double', math.radians(1.0),
              'joint to lock angle tolerance (encoder_sees_joint_when_free only)', min=0.0),
    # ROS side
    ParamSpec('joint_state_rate_hz', 'double', 125.0, '/joint_states publish rate',
              min=1.0, max=1000.0),
    ParamSpec('diagnostics_rate_hz', 'double', 4.0, '/diagnostics publish rate', min=0.1,
              max=100.0),
]


@dataclass(frozen=True)
class DriverConfig:
    bus: BusConfig
    controller: ControllerConfig
    firmata_port: str
    firmata_baudrate: int
    firmata_setup: FirmataSetup
    joint_state_rate_hz: float
    diagnostics_rate_hz: float
    autostart: bool


def build_config(values: Mapping[str, Any]) -> DriverConfig:
    """Cross-check the validated parameter values and build the core's configs."""
    names = list(values['joint_names'])
    per_joint = ('module_ids', 'min_pos_rad', 'max_pos_rad', 'max_vel_radps', 'max_acc_radps2')
    for key in per_joint:
        if len(values[key]) != len(names):
            raise ParameterError(key, f'needs one entry per joint ({len(names)})')
    if len(set(names)) != len(names):
        raise ParameterError('joint_names', 'duplicate names')
    if len(set(values['module_ids'])) != len(names):
        raise ParameterError('module_ids', 'duplicate module ids')
    clutched = list(values['clutched_joints'])
    for key in ('solenoid_pins', 'lock_sensor_pins'):
        if len(values[key]) != len(clutched):
            raise ParameterError(key, f'needs one entry per clutched joint ({len(clutched)})')
    for name in clutched:
        if name not in names:
            raise ParameterError('clutched_joints', f'{name!r} is not in joint_names')
    pins = list(values['solenoid_pins']) + list(values['lock_sensor_pins']) \
        + [values['magnet_pin']]
    if len(set(pins)) != len(pins):
        raise ParameterError('solenoid_pins', 'Firmata pins must all be different')
    grasp_pin = values['grasp_sensor_pin']
    if grasp_pin in pins:
        raise ParameterError('grasp_sensor_pin', f'pin {grasp_pin} is already used')
    joints = []
    for i, name in enumerate(names):
        lo, hi = values['min_pos_rad'][i], values['max_pos_rad'][i]
        if lo >= hi:
            raise ParameterError('min_pos_rad', f'{name}: min {lo} >= max {hi}')
        k = clutched.index(name) if name in clutched else None
        joints.append(JointConfig(
            name=name, module_id=values['module_ids'][i], min_pos_rad=lo, max_pos_rad=hi,
            max_vel_radps=values['max_vel_radps'][i], max_acc_radps2=values['max_acc_radps2'][i],
            solenoid_pin=values['solenoid_pins'][k] if k is not None else None,
            lock_sensor_pin=values['lock_sensor_pins'][k] if k is not None else None))
    bus = BusConfig(interface=values['can_interface'], channel=values['can_channel'],
                    bitrate=values['can_bitrate'], reply_timeout_s=values['reply_timeout_s'],
                    retries=values['request_retries'],
                    slcan_sleep_after_open_s=values['slcan_sleep_after_open_s'],
                    reconnect_max_s=values['can_reconnect_max_s'])
    controller = ControllerConfig(
        joints=tuple(joints), magnet_pin=values['magnet_pin'],
        grasp_sensor_pin=grasp_pin if grasp_pin >= 0 else None,
        grasp_confirm_timeout_s=values['grasp_confirm_timeout_s'],
        encoder_sees_joint_when_free=values['encoder_sees_joint_when_free'],
        home_on_activate=values['home_on_activate'],
        homing_timeout_s=values['homing_timeout_s'],
        pin_confirm_timeout_s=values['pin_confirm_timeout_s'],
        reengage_timeout_s=values['reengage_timeout_s'],
        lock_tolerance_rad=values['lock_tolerance_rad'],
        silent_after_failures=values['silent_after_failures'],
        bus_silent_timeout_s=values['bus_silent_timeout_s'],
        discovery_timeout_s=values['discovery_timeout_s'],
        state_word_every_n=values['state_word_every_n'],
        poll_rate_hz=values['poll_rate_hz'],
        watchdog_period_s=values['watchdog_period_s'])
    return DriverConfig(bus=bus, controller=controller, firmata_port=values['firmata_port'],
                        firmata_baudrate=values['firmata_baudrate'],
                        firmata_setup=FirmataSetup(
                            firmware_timeout_s=values['firmata_boot_timeout_s'],
                            confirm_timeout_s=values['firmata_confirm_timeout_s'],
                            attempts=values['firmata_setup_attempts']),
                        joint_state_rate_hz=values['joint_state_rate_hz'],
                        diagnostics_rate_hz=values['diagnostics_rate_hz'],
                        autostart=values['autostart'])
