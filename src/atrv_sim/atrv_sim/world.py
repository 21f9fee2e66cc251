"""The door-opening scene as a MuJoCo model generated in code, and the world that steps it.

The model is built from the two descriptions atrv_common.profiles reads from config/robot.yaml
(`RobotGeometry`) and config/doors.yaml (`ObjectProfile`: a hinged door or a drawer), plus the
sim-only `PhysicsConfig` (masses, gains, solver settings), so every door of doors.yaml and every
start pose of the paper is one constructor call away. The world frame IS the paper's door frame:
origin on the hinge axis at floor height, X along the closed door toward the handle, Y toward the
pull side (where the robot stands), Z up; theta1 > 0 opens toward the robot. A door hinged on the
other side is built mirrored in X so that the same convention (and the same kinematics) holds.

Parts (short local names, one function each): floor, wall with the doorway, the door on a damped
hinge with an optional closer spring and a stop angle (or the drawer on a slide with its travel),
the ATRV base in the plane (slide x, slide y, hinge yaw; velocity actuators in the body frame for
forward speed and yaw rate, a stiff lateral damper standing in for tyres that do not slip
sideways), and the arm: base_yaw_joint (PR 90, theta4) and wrist_yaw_joint (PW 70 axis 1,
theta3) about vertical axes, wrist_pitch_joint (PW 70 axis 2) held by its motor. The arm's chain
(where each joint's axis sits, which way it turns, where the magnet's face is) is the robot
description's (atrv_description, the URDF of the same robot.yaml), so the simulated arm and the
URDF cannot differ; the arm joints turn about -Z there so that their positions are the paper's
theta4 and theta3 directly. The shapes, masses and joint dynamics are the simulator's own.

Clutch, spring and magnet are not MJCF actuators but equality constraints switched per step by
`atrv_sim.physics_plants` (the motor side is a set point; the pin couples joint to it), so the
constraint solver, not a stiff PD loop, holds the arm under load.
"""

from __future__ import annotations

import collections
import functools
import math
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from atrv_common.config_files import config_file
from atrv_common.profiles import DOOR, DRAWER, ObjectProfile, RobotGeometry
from atrv_description.chain import ArmChain, ArmJoint, arm_chain
from atrv_description.urdf import ARM_JOINTS, robot_description_of
from atrv_sim.arm_wiring import SIM_PARAMS
from atrv_sim.workers import GapMeter, Workers

CLUTCHED_JOINTS = ('base_yaw_joint', 'wrist_yaw_joint')
BASE_JOINTS = ('base_x', 'base_y', 'base_yaw')

# Collision bits: robot geoms touch the environment, never each other; the environment never
# touches itself (door stops are joint limits, not contacts).
_ROBOT_BIT = 1
_ENV_BIT = 2

PLATE_HALF_M = 0.03       # the handle's steel plate: 6 x 6 cm
MAGNET_RADIUS_M = 0.025   # the electromagnet's round face: 5 cm across


@dataclass(frozen=True)
class JointDynamics:
    """Clutched-joint side of one arm joint: return spring and bearing damping."""

    spring_nm_per_rad: float
    damping_nms: float
    armature_kgm2: float = 0.01


@dataclass(frozen=True)
class PhysicsConfig:
    timestep_s: float = 0.001
    # Base drive: velocity servo gains, force limits (motor and tyre friction).
    drive_gain_ns_per_m: float = 1.0e4
    drive_force_limit_n: float = 900.0
    yaw_gain_nms: float = 1.0e5
    yaw_torque_limit_nm: float = 900.0
    lateral_gain_ns_per_m: float = 1.0e5
    lateral_force_limit_n: float = 800.0
    joints: dict[str, JointDynamics] = field(default_factory=lambda: {
        'base_yaw_joint': JointDynamics(spring_nm_per_rad=2.0, damping_nms=1.2),
        'wrist_yaw_joint': JointDynamics(spring_nm_per_rad=0.5, damping_nms=0.08,
                                         armature_kgm2=0.002),
        'wrist_pitch_joint': JointDynamics(spring_nm_per_rad=0.0, damping_nms=0.1,
                                           armature_kgm2=0.002),
    })
    clutch_solref: tuple[float, float] = (0.005, 1.0)   # pin in: stiff, critically damped
    push_solref: tuple[float, float] = (0.05, 1.0)      # test's "door pulls the arm": gentle
    pin_travel_s: float = 0.08
    lock_tolerance_rad: float = math.radians(1.0)
    # Magnet contact (MujocoArmPlant): the face sticks where it meets the plate (see
    # `magnet_contact`); the plate and the face are the model's PLATE_HALF_M, MAGNET_RADIUS_M.
    magnet_gap_m: float = 0.005           # the magnet pulls its sprung face across this gap
    magnet_mount_travel_m: float = 0.015  # sprung mount: a face this far "into" the plate presses
    magnet_edge_margin_m: float = MAGNET_RADIUS_M / 2   # face centre this far inside the edge
    magnet_tilt_rad: float = 0.26         # the mount's swivel (door_opener's max_hand_tilt_rad)
    # The weld of the grasp: the mount's rubber bushing gives a little (an arm carrying on a
    # millimetre after the magnet stuck loads it with some 60-90 N, not a peel that tears it
    # off; softer, the pulled drawer rings on it and lets go early in the paper's procedure).
    grasp_solref: tuple[float, float] = (0.01, 1.0)
    breakaway_force_n: float = 150.0
    breakaway_torque_nm: float = 50.0
    weak_magnet_factor: float = 0.1
    breakaway_filter_s: float = 0.01      # low-pass so a one-step solver spike does not count
    # Masses robot.yaml does not give (the sim's own estimates of the ATRV and the arm).
    # Wheel odometry of the skid-steer base (MujocoBasePlant): encoders over-read the distance
    # and the turn by these fractions, plus noise growing with the square root of the travel.
    wheel_slip_fraction: float = 0.0
    yaw_slip_fraction: float = 0.0
    encoder_noise_m_per_sqrt_m: float = 0.0
    encoder_noise_rad_per_sqrt_rad: float = 0.0
    odometry_noise_seed: int = 1
    base_mass_kg: float = 118.0
    arm_link_mass_kg: float = 2.5
    wrist_mass_kg: float = 1.8
    hand_mass_kg: float = 0.5


FLOOR_GAP_M = 0.01       # a full-height door leaf clears the floor by this
FULL_HEIGHT_M = 1.5      # leaves shorter than this hang centred on the handle (cabinets)


@dataclass(frozen=True)
class _Panel:
    """The box of a door leaf or a drawer front in its body frame (before mirroring)."""

    width_m: float
    height_m: float
    thickness_m: float
    bottom_m: float


def _panel(obj: ObjectProfile) -> _Panel:
    if obj.kind == DRAWER:
        return _Panel(obj.front_width_m, obj.front_height_m, obj.front_thickness_m,
                      obj.handle_height_m - obj.front_height_m / 2)
    bottom = (FLOOR_GAP_M if obj.leaf_height_m >= FULL_HEIGHT_M
              else obj.handle_height_m - obj.leaf_height_m / 2)
    return _Panel(obj.leaf_width_m, obj.leaf_height_m, obj.leaf_thickness_m, bottom)


# ---------------------------------------------------------------------------------------------
# Model builder


def _fmt(*values: float) -> str:
    return ' '.join(f'{v:.6g}' for v in values)


def _sub(parent: ET.Element, tag: str, **attrs) -> ET.Element:
    return ET.SubElement(parent, tag, {k: v for k, v in attrs.items() if v is not None})


def _env_geom(parent: ET.Element, **attrs) -> ET.Element:
    return _sub(parent, 'geom', contype=str(_ENV_BIT), conaffinity=str(_ROBOT_BIT), **attrs)


def _robot_geom(parent: ET.Element, **attrs) -> ET.Element:
    return _sub(parent, 'geom', contype=str(_ROBOT_BIT), conaffinity=str(_ENV_BIT), **attrs)


def _visual_geom(parent: ET.Element, **attrs) -> ET.Element:
    return _sub(parent, 'geom', contype='0', conaffinity='0', **attrs)


def _add_floor_and_wall(world: ET.Element, gap_x: tuple[float, float], height_m: float) -> None:
    """Floor (visual: the base is planar) and a wall at y <= 0 with a doorway over gap_x."""
    _visual_geom(world, name='floor', type='plane', size='6 6 0.1', rgba='0.8 0.8 0.75 1')
    thick, reach = 0.15, 3.0
    lo, hi = gap_x
    for name, x0, x1 in (('wall_left', lo - reach, lo), ('wall_right', hi, hi + reach)):
        _env_geom(world, name=name, type='box', pos=_fmt((x0 + x1) / 2, -thick / 2, height_m / 2),
                  size=_fmt((x1 - x0) / 2, thick / 2, height_m / 2), rgba='0.7 0.7 0.8 1')
    top = height_m - 0.1
    _env_geom(world, name='frame_top', type='box', pos=_fmt((lo + hi) / 2, -thick / 2, top + 0.05),
              size=_fmt((hi - lo) / 2, thick / 2, 0.05), rgba='0.55 0.45 0.35 1')


def _add_handle(body: ET.Element, x_m: float, knob_m: float, z_m: float) -> None:
    """Knob from the door surface out to a steel plate the magnet sticks to (site `plate`: the
    centre of its outer face, +y its normal, x and z along it)."""
    _visual_geom(body, name='knob', type='capsule', size='0.01',
                 fromto=_fmt(x_m, 0.0, z_m, x_m, knob_m - 0.004, z_m), rgba='0.6 0.6 0.6 1')
    _visual_geom(body, name='plate', type='box', pos=_fmt(x_m, knob_m - 0.002, z_m),
                 size=_fmt(PLATE_HALF_M, 0.002, PLATE_HALF_M), rgba='0.3 0.3 0.3 1')
    _sub(body, 'site', name='plate', pos=_fmt(x_m, knob_m, z_m), size='0.005')


def _add_door(world: ET.Element, obj: ObjectProfile, grasp_z: float, mirror: float) -> None:
    leaf = _panel(obj)
    door = _sub(world, 'body', name='door', pos='0 0 0')
    _sub(door, 'joint', name='door_hinge', type='hinge', axis=_fmt(0, 0, mirror),
         limited='true', range=_fmt(0.0, obj.stop_angle_rad), damping=_fmt(obj.damping),
         stiffness=_fmt(obj.closer_stiffness), armature='0.01')
    _env_geom(door, name='door_panel', type='box',
              pos=_fmt(mirror * leaf.width_m / 2, -leaf.thickness_m / 2,
                       leaf.bottom_m + leaf.height_m / 2),
              size=_fmt(leaf.width_m / 2, leaf.thickness_m / 2, leaf.height_m / 2),
              mass=_fmt(obj.mass_kg), rgba='0.65 0.5 0.3 1')
    _add_handle(door, mirror * obj.radius_m, obj.knob_m, grasp_z)


def _add_drawer(world: ET.Element, obj: ObjectProfile, grasp_z: float) -> None:
    front = _panel(obj)
    half_w = front.width_m / 2
    drawer = _sub(world, 'body', name='drawer', pos='0 0 0')
    _sub(drawer, 'joint', name='drawer_slide', type='slide', axis='0 1 0', limited='true',
         range=_fmt(0.0, obj.travel_m), damping=_fmt(obj.damping),
         stiffness=_fmt(obj.closer_stiffness), armature='0.1')
    zc = front.bottom_m + front.height_m / 2
    _env_geom(drawer, name='drawer_front', type='box', pos=_fmt(0, -front.thickness_m / 2, zc),
              size=_fmt(half_w + 0.02, front.thickness_m / 2, front.height_m / 2 + 0.02),
              mass=_fmt(obj.mass_kg), rgba='0.65 0.5 0.3 1')
    depth = obj.travel_m + 0.05
    for side in (-1, 1):
        _visual_geom(drawer, type='box', pos=_fmt(side * half_w, -depth / 2, zc),
                     size=_fmt(0.01, depth / 2, front.height_m / 2 - 0.01),
                     rgba='0.6 0.5 0.35 1')
    _add_handle(drawer, 0.0, obj.knob_m, grasp_z)


def _add_robot(world: ET.Element, robot: RobotGeometry, physics: PhysicsConfig) -> None:
    base = _sub(world, 'body', name='base', pos='0 0 0')
    for name, kind, axis in (('base_x', 'slide', '1 0 0'), ('base_y', 'slide', '0 1 0'),
                             ('base_yaw', 'hinge', '0 0 1')):
        _sub(base, 'joint', name=name, type=kind, axis=axis, damping='0', armature='0')
    half = (robot.footprint_length_m / 2, robot.footprint_width_m / 2, robot.height_m / 2)
    _robot_geom(base, name='base_body', type='box', pos=_fmt(0, 0, half[2]),
                size=_fmt(half[0] - 0.02, half[1] - 0.12, half[2] - 0.05),
                mass=_fmt(physics.base_mass_kg * 0.8), rgba='0.75 0.15 0.1 1')
    wheel_r = 0.2
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        x = sx * (half[0] - wheel_r)
        y = sy * (half[1] - 0.06)
        _robot_geom(base, name=f'tyre{i}', type='cylinder', size=_fmt(wheel_r, 0.06),
                    pos=_fmt(x, y, wheel_r), zaxis='0 1 0',
                    mass=_fmt(physics.base_mass_kg * 0.05), rgba='0.1 0.1 0.1 1')
    _sub(base, 'site', name='base_drive', pos='0 0 0.2', size='0.01')
    chain = arm_chain_of(robot)
    if tuple(j.name for j in chain.joints) != ARM_JOINTS:
        raise ValueError(f'the description\'s arm joints {[j.name for j in chain.joints]} are '
                         f'not the simulated {list(ARM_JOINTS)}')
    pr90_yaw, pw70_yaw, pw70_pitch = chain.joints
    arm_pos = pr90_yaw.origin_m
    _visual_geom(base, name='pr90', type='cylinder', size='0.05 0.08',
                 pos=_fmt(arm_pos[0], arm_pos[1], arm_pos[2] - 0.09), rgba='0.2 0.2 0.25 1',
                 mass='0')
    _visual_geom(base, name='mast', type='cylinder', size='0.03',
                 fromto=_fmt(arm_pos[0], arm_pos[1], half[2] * 2, arm_pos[0], arm_pos[1],
                             arm_pos[2] - 0.17),
                 rgba='0.4 0.4 0.4 1', mass='0')

    def arm_joint(body: ET.Element, joint: ArmJoint) -> None:
        dyn = physics.joints[joint.name]
        _sub(body, 'joint', name=joint.name, type='hinge', axis=_fmt(*joint.axis),
             damping=_fmt(dyn.damping_nms), stiffness=_fmt(dyn.spring_nm_per_rad),
             armature=_fmt(dyn.armature_kgm2))

    def unit(vector: tuple[float, ...]) -> list[float]:
        length = math.sqrt(sum(v * v for v in vector))
        return [v / length for v in vector]

    def along(vector: tuple[float, ...], start_m: float, end_short_m: float) -> str:
        """`fromto` of a capsule on the segment from the origin to `vector`, `start_m` in from
        the origin and `end_short_m` short of the end."""
        u = unit(vector)
        return _fmt(*(start_m * c for c in u), *(v - end_short_m * c for v, c in zip(vector, u)))

    arm = _sub(base, 'body', name='arm', pos=_fmt(*arm_pos))
    arm_joint(arm, pr90_yaw)
    _robot_geom(arm, name='arm_link', type='capsule', size='0.025',
                fromto=along(pw70_yaw.origin_m, 0.06, 0.06),
                mass=_fmt(physics.arm_link_mass_kg), rgba='0.3 0.3 0.35 1')
    wrist = _sub(arm, 'body', name='wrist', pos=_fmt(*pw70_yaw.origin_m))
    arm_joint(wrist, pw70_yaw)
    _robot_geom(wrist, name='pw70', type='cylinder', size='0.045 0.05',
                mass=_fmt(physics.wrist_mass_kg), rgba='0.2 0.2 0.25 1')
    hand = _sub(wrist, 'body', name='hand', pos=_fmt(*pw70_pitch.origin_m))
    arm_joint(hand, pw70_pitch)
    _robot_geom(hand, name='hand_link', type='capsule', size='0.018',
                fromto=along(chain.magnet_m, 0.05, 0.035),
                mass=_fmt(physics.hand_mass_kg), rgba='0.35 0.35 0.4 1')
    face = unit(chain.magnet_m)
    _visual_geom(hand, name='magnet', type='cylinder', size=_fmt(MAGNET_RADIUS_M, 0.006),
                 zaxis=_fmt(*(0.0 - u for u in face)),
                 pos=_fmt(*(v - 0.006 * u for v, u in zip(chain.magnet_m, face))),
                 rgba='0.1 0.1 0.6 1', mass='0.05')
    _sub(hand, 'site', name='magnet', pos=_fmt(*chain.magnet_m), size='0.005')


@functools.lru_cache(maxsize=16)
def simulated_robot_description(robot: RobotGeometry) -> str:
    """The URDF of the simulated robot of this geometry, with the simulated driver's limits
    (xacro, once per geometry)."""
    return robot_description_of(robot, driver_params=config_file(SIM_PARAMS))


def arm_chain_of(robot: RobotGeometry) -> ArmChain:
    """The arm's chain of the simulated robot's description; the chain ignores the limits."""
    return arm_chain(simulated_robot_description(robot))


def build_mjcf(robot: RobotGeometry, obj: ObjectProfile,
               physics: PhysicsConfig | None = None) -> str:
    """MJCF text of the whole scene (see the module docstring for frames and parts)."""
    physics = physics or PhysicsConfig()
    if obj.kind not in (DOOR, DRAWER):
        raise ValueError(f"object '{obj.name}': kind must be door or drawer, not {obj.kind!r}")
    if obj.opens_toward != 'pull':
        raise ValueError(f"object '{obj.name}': only pull doors are modelled")
    if obj.hinge_side not in ('left', 'right'):
        raise ValueError(f"object '{obj.name}': hinge_side must be left or right")
    mirror = 1.0 if obj.hinge_side == 'right' else -1.0
    root = ET.Element('mujoco', model=f'atrv_{obj.name}')
    _sub(root, 'compiler', angle='radian', autolimits='true')
    _sub(root, 'option', timestep=_fmt(physics.timestep_s), integrator='implicitfast',
         gravity='0 0 -9.81')
    visual = _sub(root, 'visual')
    _sub(visual, 'global', offwidth='640', offheight='480')
    world = _sub(root, 'worldbody')
    _sub(world, 'light', pos='0 0 4', dir='0 0 -1', directional='true')
    panel = _panel(obj)
    if obj.kind == DOOR:
        gap = sorted((-0.01 * mirror, mirror * (panel.width_m + 0.01)))
        _add_floor_and_wall(world, (gap[0], gap[1]),
                            max(2.3, panel.bottom_m + panel.height_m + 0.2))
        _add_door(world, obj, robot.grasp_height_m, mirror)
        target = 'door'
    else:
        half = panel.width_m / 2 + 0.03
        _add_floor_and_wall(world, (-half, half), 2.3)
        _add_drawer(world, obj, robot.grasp_height_m)
        target = 'drawer'
    _add_robot(world, robot, physics)

    equality = _sub(root, 'equality')
    for joint in ARM_JOINTS:
        _sub(equality, 'joint', name=f'clutch_{joint}', joint1=joint, polycoef='0 0 0 0 0',
             solref=_fmt(*physics.clutch_solref), active='true')
        _sub(equality, 'joint', name=f'push_{joint}', joint1=joint, polycoef='0 0 0 0 0',
             solref=_fmt(*physics.push_solref), active='false')
    _sub(equality, 'weld', name='grasp', body1='hand', body2=target, active='false',
         solref=_fmt(*physics.grasp_solref))

    actuator = _sub(root, 'actuator')
    for name, gear, kv, limit in (
            ('drive', '1 0 0 0 0 0', physics.drive_gain_ns_per_m, physics.drive_force_limit_n),
            ('lateral', '0 1 0 0 0 0', physics.lateral_gain_ns_per_m,
             physics.lateral_force_limit_n),
            ('turn', '0 0 0 0 0 1', physics.yaw_gain_nms, physics.yaw_torque_limit_nm)):
        _sub(actuator, 'velocity', name=name, site='base_drive', gear=gear, kv=_fmt(kv),
             forcelimited='true', forcerange=_fmt(-limit, limit))
    ET.indent(root)
    return ET.tostring(root, encoding='unicode')


# ---------------------------------------------------------------------------------------------
# Start poses (the paper's Fig. 1 chain, door closed)


@dataclass(frozen=True)
class StartPose:
    """Where to put the robot: base_link pose in the door frame and the arm joint angles."""

    base_x_m: float
    base_y_m: float
    base_yaw_rad: float
    base_yaw_joint_rad: float = 0.0
    wrist_yaw_joint_rad: float = 0.0


def grasp_start_pose(robot: RobotGeometry, obj: ObjectProfile, theta3_rad: float,
                     gamma_rad: float) -> StartPose:
    """The paper's start pose: object shut, magnet on the plate, arm at theta3, theta4 = gamma -
    theta3, platform heading gamma from +Y (positive toward the hinge)."""
    mirror = 1.0 if (obj.kind == DRAWER or obj.hinge_side == 'right') else -1.0
    handle_x = obj.radius_m if obj.kind == DOOR else 0.0
    reach = obj.knob_m + robot.hand_length_m
    # Platform point (PR 90 axis) in the unmirrored frame: eq. 4 with theta1 = theta2 = 0.
    px = handle_x - robot.arm_length_m * math.sin(theta3_rad)
    py = reach + robot.arm_length_m * math.cos(theta3_rad)
    yaw = gamma_rad + math.pi / 2
    if mirror < 0:
        px, yaw = -px, math.pi - yaw
    c, s = math.cos(yaw), math.sin(yaw)
    bx = px - (c * robot.mount_x_m - s * robot.mount_y_m)
    by = py - (s * robot.mount_x_m + c * robot.mount_y_m)
    theta4 = gamma_rad - theta3_rad
    return StartPose(bx, by, yaw, mirror * theta4, mirror * theta3_rad)


# ---------------------------------------------------------------------------------------------
# The world


@dataclass(frozen=True)
class SimEvent:
    time_s: float
    kind: str
    detail: str

    def text(self) -> str:
        return f'{self.kind}: {self.detail}'


class StepHook:
    """A part that acts every physics step (dm_control's before_step / after_step shape)."""

    def before_step(self, world: World) -> None:  # pragma: no cover - interface
        pass

    def after_step(self, world: World) -> None:  # pragma: no cover - interface
        pass

    def reset(self, world: World) -> None:  # pragma: no cover - interface
        pass


def _part_of(body_name: str) -> str:
    if body_name in ('arm', 'wrist', 'hand'):
        return 'arm'
    return body_name


class World:
    """One MuJoCo model + data, stepped by exactly one thread; everything else talks to it
    through the plants (thread-safe set points and snapshots) or `snapshot()`.

    Collision events are edge-triggered per (environment part, robot part) pair; `collisions`
    keeps every pair seen since the last reset (the validation reports them).
    """

    def __init__(self, robot: RobotGeometry, obj: ObjectProfile,
                 physics: PhysicsConfig | None = None, start: StartPose | None = None,
                 door_opening: float = 0.0, snapshot_every: int = 10) -> None:
        from atrv_sim.physics_plants import MujocoArmPlant, MujocoBasePlant

        self.robot = robot
        self.obj = obj
        self.physics = physics or PhysicsConfig()
        self.xml = build_mjcf(self.robot, self.obj, self.physics)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.dt_s = self.model.opt.timestep
        self.object_joint = 'door_hinge' if self.obj.kind == DOOR else 'drawer_slide'
        self._qadr = {n: int(self.model.joint(n).qposadr[0])
                      for n in (*BASE_JOINTS, *ARM_JOINTS, self.object_joint)}
        self._vadr = {n: int(self.model.joint(n).dofadr[0]) for n in self._qadr}
        self._geom_part = []
        for g in range(self.model.ngeom):
            body = self.model.body(int(self.model.geom_bodyid[g])).name
            self._geom_part.append(_part_of(body) if body else 'world')
        for g in range(self.model.ngeom):
            name = self.model.geom(g).name
            if self._geom_part[g] == 'world' and name.startswith(('wall', 'frame')):
                self._geom_part[g] = name.split('_')[0]
        self._robot_parts = {'base', 'arm'}
        self._contacts_now: set[tuple[str, str]] = set()
        self.collisions: set[tuple[str, str]] = set()
        self.events: collections.deque[SimEvent] = collections.deque(maxlen=1000)
        self._listeners: list[Callable[[SimEvent], None]] = []
        self._snapshot_lock = threading.Lock()
        self._snapshot: dict[str, tuple[float, float]] = {}
        self._snapshot_every = max(1, snapshot_every)
        self.steps = 0
        self.steps_total = 0
        self.base = MujocoBasePlant(self)
        self.arm = MujocoArmPlant(self)
        self.hooks: list[StepHook] = [self.base, self.arm]
        self._start = start
        self._door_opening0 = door_opening
        self.reset(start, door_opening)

    # -- set-up -------------------------------------------------------------------------------
    def qadr(self, joint: str) -> int:
        return self._qadr[joint]

    def vadr(self, joint: str) -> int:
        return self._vadr[joint]

    def reset(self, start: StartPose | None = None, door_opening: float | None = None) -> None:
        """Back to the start: object at `door_opening`, robot at `start` (or the last one)."""
        if start is not None:
            self._start = start
        if door_opening is not None:
            self._door_opening0 = door_opening
        mujoco.mj_resetData(self.model, self.data)
        pose = self._start or StartPose(0.0, 2.0, math.pi / 2)
        q = self.data.qpos
        q[self._qadr['base_x']] = pose.base_x_m
        q[self._qadr['base_y']] = pose.base_y_m
        q[self._qadr['base_yaw']] = pose.base_yaw_rad
        q[self._qadr['base_yaw_joint']] = pose.base_yaw_joint_rad
        q[self._qadr['wrist_yaw_joint']] = pose.wrist_yaw_joint_rad
        q[self._qadr[self.object_joint]] = self._door_opening0
        self.steps = 0
        self._contacts_now.clear()
        self.collisions.clear()
        self.events.clear()
        for hook in self.hooks:
            hook.reset(self)
        mujoco.mj_forward(self.model, self.data)
        self._check_contacts()
        self._take_snapshot()

    def add_listener(self, callback: Callable[[SimEvent], None]) -> None:
        """`callback(event)` runs on the physics thread: keep it short (e.g. queue a publish)."""
        self._listeners.append(callback)

    def emit(self, kind: str, detail: str) -> None:
        event = SimEvent(self.time_s, kind, detail)
        self.events.append(event)
        for callback in list(self._listeners):
            callback(event)

    # -- stepping (physics thread only) -----------------------------------------------------
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def step(self, n: int = 1) -> None:
        m, d = self.model, self.data
        for _ in range(n):
            for hook in self.hooks:
                hook.before_step(self)
            mujoco.mj_step(m, d)
            self.steps += 1
            self.steps_total += 1
            for hook in self.hooks:
                hook.after_step(self)
            if d.ncon:
                self._check_contacts()
            elif self._contacts_now:
                self._contacts_now.clear()
                self.base.set_touching(0)
            if self.steps % self._snapshot_every == 0:
                self._take_snapshot()

    def _check_contacts(self) -> None:
        d = self.data
        now: set[tuple[str, str]] = set()
        bumpers = 0
        for i in range(d.ncon):
            c = d.contact[i]
            a, b = self._geom_part[c.geom1], self._geom_part[c.geom2]
            if a in self._robot_parts:
                a, b = b, a
            if b in self._robot_parts and a not in self._robot_parts:
                now.add((a, b))
                if b == 'base':
                    bumpers |= self._bumper_bit(c.pos)
        self.base.set_touching(bumpers)
        for pair in now - self._contacts_now:
            self.collisions.add(pair)
            self.emit('collision', f'{pair[0]} {pair[1]}')
        self._contacts_now = now

    def _bumper_bit(self, point: np.ndarray) -> int:
        """1 (front bumper) when `point` lies ahead of the base's centre, else 2 (rear)."""
        q = self.data.qpos
        yaw = float(q[self._qadr['base_yaw']])
        ahead = (math.cos(yaw) * (point[0] - q[self._qadr['base_x']])
                 + math.sin(yaw) * (point[1] - q[self._qadr['base_y']]))
        return 1 if ahead >= 0.0 else 2

    def _take_snapshot(self) -> None:
        q, v = self.data.qpos, self.data.qvel
        snap = {n: (float(q[self._qadr[n]]), float(v[self._vadr[n]])) for n in self._qadr}
        snap['time'] = (self.time_s, 0.0)
        with self._snapshot_lock:
            self._snapshot = snap

    # -- readings ---------------------------------------------------------------------------
    def snapshot(self) -> dict[str, tuple[float, float]]:
        """(position, velocity) per joint name as of the last snapshot step; thread-safe."""
        with self._snapshot_lock:
            return dict(self._snapshot)

    def opening(self) -> float:
        """Door angle (rad) or drawer travel (m) now (physics thread)."""
        return float(self.data.qpos[self._qadr[self.object_joint]])

    def site_pos(self, name: str) -> np.ndarray:
        return self.data.site(name).xpos.copy()


class RealTimeLoop:
    """Steps a world on its own thread, paced to wall-clock time (`rate` x real time).

    Behind by more than `max_lag_s` (a stalled machine), it drops the backlog rather than
    sprinting, and counts the overrun; `real_time_factor()` says how fast it really ran.
    """

    def __init__(self, world: World, rate: float = 1.0, max_lag_s: float = 0.1,
                 lock: threading.Lock | None = None) -> None:
        self.world = world
        self.rate = rate
        self.max_lag_s = max_lag_s
        self.lock = lock or threading.Lock()
        self.overruns = 0
        self.gaps = GapMeter()
        self._workers = Workers()
        self._stop = self._workers.stop_event
        self._wall0 = 0.0
        self._sim0 = 0.0
        self._sample = (time.monotonic(), 0)

    def start(self) -> None:
        self._workers.start((self._run, 'sim_world_physics'))

    def stop(self) -> None:
        self._workers.stop()

    def real_time_factor(self) -> float:
        """Sim seconds per wall second since start()."""
        wall = time.monotonic() - self._wall0
        return (self.world.time_s - self._sim0) / wall if wall > 0 else 0.0

    def sample_real_time_factor(self) -> float:
        """Sim seconds per wall second since the previous call (steps count, not sim time:
        a reset in between does not distort it)."""
        now, steps = time.monotonic(), self.world.steps_total
        last_wall, last_steps = self._sample
        self._sample = (now, steps)
        wall = now - last_wall
        return (steps - last_steps) * self.world.dt_s / wall if wall > 0 else 0.0

    def _run(self) -> None:
        dt = self.world.dt_s
        self._wall0 = time.monotonic()
        self._sim0 = self.world.time_s
        self._sample = (self._wall0, self.world.steps_total)
        origin_wall, origin_sim = self._wall0, self._sim0
        while not self._stop.is_set():
            self.gaps.note(time.monotonic())
            target = origin_sim + (time.monotonic() - origin_wall) * self.rate
            behind = target - self.world.time_s
            if behind > self.max_lag_s:
                self.overruns += 1
                origin_wall, origin_sim = time.monotonic(), self.world.time_s
                continue
            n = int(behind / dt)
            if n > 0:
                with self.lock:
                    self.world.step(min(n, 50))
            else:
                time.sleep(max(0.0, dt - behind) / self.rate)
