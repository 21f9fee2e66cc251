"""Bring the simulated stack up part by part, and say which part failed (ROS-free).

The parts are the nodes of bringup.yaml's `sim` variant (`atrv_bringup.description`, which the
launch files read too), in its order, the lifecycle manager last. Each is started from the
colcon install space with config/sim.yaml in one domain of its own (`atrv_trials.processes`),
then waited for until its node is on the graph (the first part alone, then the others started
together); then the lifecycle manager's ~/startup brings the lifecycle nodes to active. The
checks are handed in (`is_up`, `startup`), so this module never imports rclpy. Parts are
awaited in order, so the first one that dies, never appears or fails its lifecycle transition
is the one named in the `StackError`.

`stack_parameters` is the one place where the parts' settings that must agree are derived from
each other (the demo, the sweep and the full-stack tests all use it): sim_world builds the
object door_opener was told about and spawns the robot where door_opener expects it (the odom
origin; door_opener has the door's hinge pose in odom), the drivers point at the run's own
device directory, and door_opener's overrides are checked against its declared parameters.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from atrv_bringup.description import Bringup, NodeSpec, load_bringup, robot_description_xml
from atrv_bringup.lifecycle_sequence import parse_failure
from atrv_common.config_files import config_file
from atrv_common.params import validate
from atrv_common.profiles import read_sections
from atrv_trials.processes import (
    DomainLease,
    ManagedProcess,
    ProcessGroup,
    allocate_domain,
    find_install_dir,
)
from door_opening_behavior import opener_params
from door_opening_behavior.approach import Pose2D

BRINGUP_VARIANT = 'sim'


class StackError(RuntimeError):
    """A part of the stack failed; `part` names it, `log_tail` is the end of its output."""

    def __init__(self, part: str, reason: str, log_tail: str = '') -> None:
        super().__init__(f'{part}: {reason}')
        self.part = part
        self.reason = reason
        self.log_tail = log_tail


def log_tail(proc: ManagedProcess, lines: int = 15) -> str:
    return '\n'.join(proc.log().rstrip().splitlines()[-lines:])


def _bringup_file(value: str, name: str) -> str:
    """An absolute path for a node's file parameter ('' = the installed atrv_bringup copy)."""
    return str(config_file(name, value or None).resolve())


def sim_spawn_pose(door_in_odom: Pose2D) -> Pose2D:
    """base_link's start pose in the door frame (sim_world's frame) for a robot that starts at
    the odom origin facing +x, given the door's hinge pose in odom (door_opener's parameters)."""
    return door_in_odom.inverse()


START = '/door_opening/start'
START_FROM_GRASP = '/door_opening/start_from_grasp'
# per start service: the refusals that only mean "not yet" (door_opener's inputs still coming up)
NOT_READY = {START: ('not ready',),
             START_FROM_GRASP: ('not ready', 'no /odom',
                                'no plan from the grasp: arm joint angles unknown')}


def sim_at_grasp(theta3_0_rad: float, gamma_rad: float) -> dict[str, dict[str, Any]]:
    """sim_world's overrides for a robot spawned with the magnet on the handle plate at the
    paper's theta3(0) / gamma (its object's own frame), for a trial started through
    /door_opening/start_from_grasp; homed already, since homing would pull the magnet off."""
    return {'sim_world': {'start_mode': 'grasp', 'start_theta3_rad': float(theta3_0_rad),
                          'start_gamma_rad': float(gamma_rad), 'homed_at_start': True}}


def stack_parameters(params_file: Path, overrides: Mapping[str, Mapping[str, Any]],
                     device_dir: Path) -> dict[str, dict[str, Any]]:
    """Per-part `-p` overrides that make one consistent simulated stack.

    `overrides` (part label -> name -> value) are the caller's trial settings; door_opener's are
    validated against its parameter list (ParameterError names a misspelt or bad one). Raises
    ValueError when the settings contradict each other (e.g. a drive speed the base bridge
    would clamp).
    """
    sections = read_sections(params_file)
    out: dict[str, dict[str, Any]] = {k: dict(v) for k, v in overrides.items()}
    opener_over = out.setdefault('door_opener', {})
    string_params = {p.name for p in opener_params.PARAMS if p.type == 'string'}
    for name, value in list(opener_over.items()):
        if name in string_params and isinstance(value, (int, float)) \
                and not isinstance(value, bool):
            opener_over[name] = repr(float(value))     # theta3_0/gamma: a number or 'auto'
    opener = validate(opener_params.PARAMS, {**sections.get('door_opener', {}), **opener_over})
    doors_file = _bringup_file(opener['doors_file'], 'doors.yaml')
    robot_file = _bringup_file(opener['robot_file'], 'robot.yaml')
    opener_over.update(doors_file=doors_file, robot_file=robot_file)
    door = Pose2D(*(opener[k] for k in opener_params.DOOR_POSE))
    spawn = sim_spawn_pose(door)
    sim = {'device_dir': str(device_dir), 'object': opener[opener_params.OBJECT_PROFILE],
           'doors_file': doors_file, 'robot_file': robot_file, 'start_mode': 'pose',
           'start_x_m': round(spawn.x_m, 9), 'start_y_m': round(spawn.y_m, 9),
           'start_yaw_rad': round(spawn.yaw_rad, 9)}
    out['sim_world'] = {**sim, **out.get('sim_world', {})}
    world = {**sections.get('sim_world', {}), **out['sim_world']}
    dev = Path(world['device_dir'])
    out['base_bridge'] = {'port': str(dev / world.get('rflex_device_name', 'rflex')),
                          **out.get('base_bridge', {})}
    out['arm_driver'] = {'can_channel': str(dev / world.get('can_device_name', 'can0')),
                         'firmata_port': str(dev / world.get('firmata_device_name', 'firmata')),
                         **out.get('arm_driver', {})}
    bridge = {**sections.get('base_bridge', {}), **out['base_bridge']}
    for mine, theirs in (('drive_speed_mps', 'max_speed_mps'),
                         ('drive_accel_mps2', 'max_accel_mps2')):
        if theirs in bridge and float(opener[mine]) > float(bridge[theirs]) + 1e-9:
            raise ValueError(f'door_opener.{mine} {opener[mine]} exceeds base_bridge.{theirs} '
                             f'{bridge[theirs]}: the bridge would clamp the drive-away')
    return out


@dataclass
class SimStack:
    """The processes of one simulated run; `stop()` ends them all by PID."""

    log_dir: Path
    params_file: Path
    overrides: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    bringup: Bringup | None = None      # default: bringup.yaml's sim variant, as installed
    install: Path | None = None
    cwd: Path | None = None
    startup_timeout_s: float = 30.0
    lease: DomainLease | None = None
    group: ProcessGroup | None = None
    procs: dict[str, ManagedProcess] = field(default_factory=dict)

    @property
    def domain_id(self) -> int:
        assert self.lease is not None, 'allocate() first'
        return self.lease.domain_id

    def allocate(self) -> int:
        if self.lease is None:
            self.lease = allocate_domain()
            self.log_dir.mkdir(parents=True, exist_ok=True)
            self.group = ProcessGroup(self.lease.domain_id, self.log_dir,
                                      install=self.install or find_install_dir(), cwd=self.cwd)
        return self.lease.domain_id

    def _share(self, package: str) -> Path:
        assert self.group is not None
        return self.group.install / package / 'share' / package

    def installed(self, part: NodeSpec) -> bool:
        """Its executable (and robot description) is in the install space run from."""
        assert self.group is not None
        urdf = part.robot_description_file(self._share)
        return ((self.group.install / part.package / 'lib' / part.package /
                 part.executable).exists() and (urdf is None or urdf.is_file()))

    def parts(self) -> Bringup:
        """The bring-up this stack runs, without the optional parts that are not installed."""
        self.allocate()
        if self.bringup is None:
            self.bringup = load_bringup(BRINGUP_VARIANT)
        return self.bringup.installed(self.installed)

    def start(self, is_up: Callable[[NodeSpec], bool],
              startup: Callable[[NodeSpec], tuple[bool, str]],
              progress: Callable[[str], None] = lambda text: None) -> None:
        """Start the first part and wait for it (in the simulated stack the hardware's
        stand-in, whose device links the drivers open), then every other part at once, each
        awaited in the bring-up's order; then `startup(manager)` (its ~/startup: the lifecycle
        nodes to active). Raise StackError naming the first part that fails. Started together,
        the rest come up in the time of the slowest rather than of all of them in turn; nothing
        needs another before its ~/startup (the manager configures the drivers then)."""
        bringup = self.parts()
        for name in bringup.skipped:
            progress(f'{name}: not installed, left out')
        managed = bringup.overrides(manager_autostart=False)
        first, *rest = bringup.all_nodes
        for group in ([first], rest):
            started, failed = [], None
            for part in group:
                progress(f'starting {part.name}')
                try:
                    self.start_part(part, managed.get(part.name, {}))
                except StackError as exc:    # raised after the parts before it are judged
                    failed = exc
                    break
                started.append(part)
            for part in started:
                self.wait_up(part, is_up)
                progress(f'{part.name} is up')
            if failed is not None:
                raise failed
        manager = bringup.manager
        progress(f'{manager.name}: configuring, then activating '
                 f'{", ".join(bringup.lifecycle_nodes)}')
        ok, message = self._while_alive(lambda: startup(manager))
        if not ok:
            failed = parse_failure(message)
            label = failed[0].strip('/') if failed and failed[0].strip('/') in self.procs \
                else manager.name
            reason = message.split(': ', 1)[1] if label != manager.name else message
            raise StackError(label, f'{reason} (lifecycle_manager startup)',
                             log_tail(self.procs[label]))
        progress(f'{manager.name}: {message}')

    def _while_alive(self, call: Callable[[], tuple[bool, str]]) -> tuple[bool, str]:
        """`call()`'s result, raising StackError as soon as a part's process ends meanwhile."""
        result: list[tuple[bool, str]] = []
        errors: list[BaseException] = []

        def run() -> None:
            try:
                result.append(call())
            except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
                errors.append(exc)
        worker = threading.Thread(target=run, name='stack-startup', daemon=True)
        worker.start()
        while worker.is_alive():
            self.check_alive()
            worker.join(timeout=0.1)
        if errors:
            raise errors[0]
        return result[0]

    def start_part(self, part: NodeSpec,
                   managed: Mapping[str, object] | None = None) -> ManagedProcess:
        """Start one part: the params file, then the bring-up's settings (`managed`), then this
        run's overrides."""
        assert self.group is not None
        ros_args = ros_param_args({**(managed or {}), **self.overrides.get(part.name, {})})
        try:
            params_file = self._params_file(part)
            proc = self.group.start(part.package, part.executable, params_file=params_file,
                                    ros_args=ros_args, node_name=part.name)
        except (FileNotFoundError, PermissionError, OSError, ValueError) as exc:
            raise StackError(part.name, f'cannot start {part.package}/{part.executable}: '
                                        f'{exc}') from exc
        self.procs[part.name] = proc
        return proc

    def _params_file(self, part: NodeSpec) -> Path:
        """config/sim.yaml, or for robot_state_publisher a file with its URDF."""
        urdf = part.robot_description_file(self._share)
        if urdf is None:
            return self.params_file
        path = self.log_dir / f'{part.name}.params.yaml'
        path.write_text(yaml.safe_dump({part.name: {'ros__parameters': {
            'robot_description': robot_description_xml(urdf, self.params_file)}}}))
        return path

    def wait_up(self, part: NodeSpec, is_up: Callable[[NodeSpec], bool]) -> None:
        proc = self.procs[part.name]
        deadline = time.monotonic() + self.startup_timeout_s
        while True:
            self.check_alive()
            if is_up(part):
                return
            if time.monotonic() >= deadline:
                raise StackError(part.name, f'never came up: node {part.fq_name} not on the '
                                            f'graph after {self.startup_timeout_s:.0f} s',
                                 log_tail(proc))
            time.sleep(0.1)

    def check_alive(self) -> None:
        """Raise StackError for the first started part whose process has ended."""
        for label, proc in self.procs.items():
            if not proc.alive():
                raise StackError(label, f'process exited with status {proc.popen.returncode} '
                                        f'(log: {proc.log_path})', log_tail(proc))

    def stop(self) -> None:
        if self.group is not None:
            self.group.stop_all()
        if self.lease is not None:
            self.lease.release()
            self.lease = None

    def __enter__(self) -> SimStack:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def ros_param_args(values: Mapping[str, object]) -> list[str]:
    """`--ros-args` items setting these parameters (`-p name:=value` each)."""
    args: list[str] = []
    for key, value in values.items():
        args += ['-p', f'{key}:={_ros_value(value)}']
    return args


def _ros_value(value: object) -> str:
    """A `-p name:=value` value: rcl reads it as YAML, so a string that YAML would read as
    something else (a number, a bool, empty) is quoted to stay a string."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_ros_value(v) for v in value) + ']'
    if isinstance(value, str):
        try:
            same = yaml.safe_load(value) == value
        except yaml.YAMLError:
            same = False
        return value if same and value else "'" + value.replace("'", "''") + "'"
    return str(value)


def bench_stack(out: Path, overrides: Mapping[str, Mapping[str, Any]]) -> SimStack:
    """A simulated stack on sim.yaml for a benchmark: `overrides` (part -> name -> value) over
    the file's, devices and logs under `out`, and no trial_recorder (a benchmark reads the
    topics itself)."""
    params_file = config_file('sim.yaml')
    params = stack_parameters(params_file, overrides, out / 'dev')
    bringup = load_bringup(BRINGUP_VARIANT)
    bringup = replace(bringup, nodes=tuple(n for n in bringup.nodes
                                           if n.name != 'trial_recorder'))
    return SimStack(log_dir=out / 'logs', params_file=params_file, overrides=params,
                    bringup=bringup, cwd=Path.cwd())
