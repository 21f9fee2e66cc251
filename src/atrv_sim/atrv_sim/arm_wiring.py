"""How the emulated arm is wired: read from the arm driver's own section of a params file.

The emulated PowerCube modules must answer on the ids the driver polls and the emulated Firmata
board must have its solenoids, lock sensors, magnet and grasp sensor on the driver's pins. So
that the pin map and the module ids exist once, sim_world and arm_emulator read them from the
`arm_driver:` section of the params file they were started with (the one the driver gets too;
without one, the installed sim.yaml's). Plain YAML: the simulator does not import the driver; a
key the section leaves to the driver's default is an error here, naming the key.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from atrv_common.config_files import config_file
from atrv_common.params import ParameterError, ParamSpec
from atrv_common.profiles import read_node_parameters
from atrv_sim.firmata_emulator import FirmataEmulatorConfig

DRIVER_SECTION = 'arm_driver'
SIM_PARAMS = 'sim.yaml'

# The parameters of sim_world and arm_emulator that say where the wiring is.
# The emulated devices' own behaviour (not wiring), the same in sim_world and arm_emulator.
ARM_DEVICE_PARAM_SPECS = [
    ParamSpec('silent_module_joint', 'string', 'wrist_yaw_joint',
              'the module /sim/fault/silent_module silences'),
    ParamSpec('module_watchdog_timeout_s', 'double', 0.25,
              'a module whose watchdog is armed stops this long after the last refresh',
              min=0.01, max=10.0),
    ParamSpec('firmata_boot_s', 'double', 2.0,
              'the Firmata board resets when its port is opened and boots this long '
              '(bootloader + version blink; an Arduino takes 1-3 s)', min=0.0, max=10.0),
]

WIRING_PARAM_SPECS = [
    ParamSpec('driver_params_file', 'string', '',
              'params file whose arm driver section wires the PowerCube modules and the Firmata '
              'board ("" = the last --params-file of this node that has that section, else '
              'atrv_bringup\'s sim.yaml)'),
    ParamSpec('driver_section', 'string', DRIVER_SECTION,
              "the arm driver's section in that file (its node name)"),
]


@dataclass(frozen=True)
class ArmWiring:
    """The driver's view of the arm's buses: one module per joint, pins per clutched joint."""

    joint_names: tuple[str, ...]
    module_ids: tuple[int, ...]
    can_bitrate: int
    clutched_joints: tuple[str, ...]
    solenoid_pins: tuple[int, ...]
    lock_sensor_pins: tuple[int, ...]
    magnet_pin: int
    grasp_sensor_pin: int       # -1: no grasp-contact sensor

    def firmata_config(self, boot_s: float = 2.0) -> FirmataEmulatorConfig:
        """The Firmata board with these pins (booting `boot_s` after each reset)."""
        return FirmataEmulatorConfig(
            boot_s=boot_s,
            solenoid_pins=tuple(zip(self.clutched_joints, self.solenoid_pins)),
            lock_sensor_pins=tuple(zip(self.clutched_joints, self.lock_sensor_pins)),
            magnet_pin=self.magnet_pin,
            grasp_sensor_pin=self.grasp_sensor_pin if self.grasp_sensor_pin >= 0 else None)


def _ints(values: Mapping[str, Any], key: str) -> tuple[int, ...]:
    value = values[key]
    if not isinstance(value, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise ValueError(f'{key} must be a list of integers, got {value!r}')
    return tuple(value)


def _names(values: Mapping[str, Any], key: str) -> tuple[str, ...]:
    value = values[key]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f'{key} must be a list of names, got {value!r}')
    return tuple(value)


def _int(values: Mapping[str, Any], key: str) -> int:
    value = values[key]
    if not isinstance(value, int) or isinstance(value, bool):
        raise ValueError(f'{key} must be an integer, got {value!r}')
    return value


def wiring_from_parameters(values: Mapping[str, Any]) -> ArmWiring:
    """The wiring from the driver's parameters (its section's `ros__parameters`)."""
    keys = ('joint_names', 'module_ids', 'can_bitrate', 'clutched_joints', 'solenoid_pins',
            'lock_sensor_pins', 'magnet_pin', 'grasp_sensor_pin')
    missing = [k for k in keys if k not in values]
    if missing:
        raise ValueError(f'{missing[0]} is not set (the emulators need it explicitly)')
    wiring = ArmWiring(
        joint_names=_names(values, 'joint_names'), module_ids=_ints(values, 'module_ids'),
        can_bitrate=_int(values, 'can_bitrate'),
        clutched_joints=_names(values, 'clutched_joints'),
        solenoid_pins=_ints(values, 'solenoid_pins'),
        lock_sensor_pins=_ints(values, 'lock_sensor_pins'),
        magnet_pin=_int(values, 'magnet_pin'), grasp_sensor_pin=_int(values, 'grasp_sensor_pin'))
    if len(wiring.module_ids) != len(wiring.joint_names):
        raise ValueError(f'module_ids needs one id per joint ({len(wiring.joint_names)})')
    for key in ('solenoid_pins', 'lock_sensor_pins'):
        if len(getattr(wiring, key)) != len(wiring.clutched_joints):
            raise ValueError(f'{key} needs one pin per clutched joint')
    if not set(wiring.clutched_joints) <= set(wiring.joint_names):
        raise ValueError('clutched_joints must be among joint_names')
    return wiring


def load_arm_wiring(path: str | os.PathLike[str], section: str = DRIVER_SECTION) -> ArmWiring:
    """The wiring in `section` of the params file at `path`."""
    params = read_node_parameters(path, section)
    try:
        return wiring_from_parameters(params)
    except ValueError as exc:
        raise ValueError(f'{path}: {section}.{exc}') from None


def params_files_in_args(argv: Sequence[str]) -> list[str]:
    """The `--params-file` arguments within the `--ros-args` parts of a command line."""
    files, in_ros_args = [], False
    args = list(argv)
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros_args = True
        elif arg == '--':
            in_ros_args = False
        elif in_ros_args and arg == '--params-file' and i + 1 < len(args):
            files.append(args[i + 1])
    return files


def driver_params_file(given: str, section: str, argv: Sequence[str]) -> str:
    """`given`, else the last of the node's own params files that has `section`, else the
    installed sim.yaml (a node started without a params file runs the simulated robot's)."""
    if given:
        return given
    import yaml

    for path in reversed(params_files_in_args(argv)):
        with open(path, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh) or {}
        if isinstance(doc, dict) and (section in doc or f'/{section}' in doc):
            return path
    return str(config_file(SIM_PARAMS))


def wiring_from_params(p: Mapping[str, Any], argv: Sequence[str]) -> ArmWiring:
    """The wiring that WIRING_PARAM_SPECS' values point at (`argv`: the node's command line);
    raises ParameterError naming driver_params_file."""
    try:
        path = driver_params_file(p['driver_params_file'], p['driver_section'], argv)
        return load_arm_wiring(path, p['driver_section'])
    except (OSError, ValueError) as exc:
        raise ParameterError('driver_params_file', str(exc)) from None
