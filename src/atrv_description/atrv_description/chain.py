"""The arm's kinematic chain read from the URDF text, for a model built from the description
(the simulator's arm) rather than from the lengths again, and the URDF's joints as transforms
(what robot_state_publisher would broadcast, for a replay of a bag). Plain XML, no URDF
library."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

ROOT_LINK = 'base_link'
MAGNET_LINK = 'magnet_link'

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class ArmJoint:
    """A movable joint: where its axis sits in the frame of the previous movable joint's child
    (base_link for the first), fixed joints between them folded in, and its axis."""

    name: str
    origin_m: Vector
    axis: Vector


@dataclass(frozen=True)
class ArmChain:
    """base_link to the magnet: the movable joints in order and the magnet's face in the last
    joint's child frame. Every frame of the chain is parallel to base_link at zero."""

    joints: tuple[ArmJoint, ...]
    magnet_m: Vector


def _vector(element: ET.Element | None, attribute: str, default: str) -> Vector:
    text = default if element is None else element.get(attribute, default)
    x, y, z = (float(v) for v in text.split())
    return x, y, z


def arm_chain(urdf: str) -> ArmChain:
    """The chain from base_link to the magnet of a URDF; a branch, a rotated frame or a chain
    that does not end at the magnet is a ValueError naming the joint or link."""
    children: dict[str, list[ET.Element]] = {}
    for joint in ET.fromstring(urdf).iter('joint'):
        children.setdefault(joint.find('parent').get('link'), []).append(joint)
    joints: list[ArmJoint] = []
    link, offset = ROOT_LINK, (0.0, 0.0, 0.0)
    while children.get(link):
        if len(children[link]) > 1:
            raise ValueError(f'the chain branches at {link}')
        joint = children[link][0]
        origin = joint.find('origin')
        if any(_vector(origin, 'rpy', '0 0 0')):
            raise ValueError(f'{joint.get("name")}: a rotated origin is not an arm frame')
        xyz = _vector(origin, 'xyz', '0 0 0')
        offset = tuple(a + b for a, b in zip(offset, xyz))
        if joint.get('type') != 'fixed':
            joints.append(ArmJoint(joint.get('name'), offset,
                                   _vector(joint.find('axis'), 'xyz', '1 0 0')))
            offset = (0.0, 0.0, 0.0)
        link = joint.find('child').get('link')
    if link != MAGNET_LINK:
        raise ValueError(f'the chain from {ROOT_LINK} ends at {link}, not at {MAGNET_LINK}')
    return ArmChain(tuple(joints), offset)


@dataclass(frozen=True)
class UrdfJoint:
    """One joint of the URDF as a transform source: parent -> child at `origin` (xyz, rpy),
    turned by the joint's position about `axis` when it is revolute."""

    name: str
    kind: str
    parent: str
    child: str
    origin_m: Vector
    origin_rpy: Vector
    axis: Vector


def urdf_joints(urdf: str) -> list[UrdfJoint]:
    """Every joint of a URDF, in file order (what robot_state_publisher broadcasts)."""
    out = []
    for joint in ET.fromstring(urdf).iter('joint'):
        origin = joint.find('origin')
        out.append(UrdfJoint(joint.get('name'), joint.get('type'),
                             joint.find('parent').get('link'), joint.find('child').get('link'),
                             _vector(origin, 'xyz', '0 0 0'), _vector(origin, 'rpy', '0 0 0'),
                             _vector(joint.find('axis'), 'xyz', '1 0 0')))
    return out


Quaternion = tuple[float, float, float, float]   # x, y, z, w


def _quaternion_multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def _axis_angle(axis: Vector, angle_rad: float) -> Quaternion:
    norm = math.sqrt(sum(v * v for v in axis)) or 1.0
    s = math.sin(angle_rad / 2) / norm
    return axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle_rad / 2)


def _rpy(rpy: Vector) -> Quaternion:
    roll, pitch, yaw = rpy
    q = _axis_angle((1.0, 0.0, 0.0), roll)
    q = _quaternion_multiply(_axis_angle((0.0, 1.0, 0.0), pitch), q)
    return _quaternion_multiply(_axis_angle((0.0, 0.0, 1.0), yaw), q)


def joint_transform(joint: UrdfJoint, position: float = 0.0) -> tuple[Vector, Quaternion]:
    """The child's frame in the parent's (translation, quaternion x y z w) at `position` (rad
    for a revolute or continuous joint; a fixed joint ignores it)."""
    rotation = _rpy(joint.origin_rpy)
    if joint.kind in ('revolute', 'continuous'):
        rotation = _quaternion_multiply(rotation, _axis_angle(joint.axis, position))
    return joint.origin_m, rotation


def rotate(q: Quaternion, v: Vector) -> Vector:
    """`v` rotated by the unit quaternion `q`."""
    x, y, z, w = q
    vx, vy, vz = v
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)


def link_positions(joints: list[UrdfJoint], positions: dict[str, float],
                   root: str = ROOT_LINK) -> dict[str, Vector]:
    """Every link's origin in the root link's frame for these joint positions (a joint not in
    `positions` at 0): forward kinematics over the tree."""
    frames: dict[str, tuple[Vector, Quaternion]] = {root: ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))}
    pending = list(joints)
    while pending:
        rest = [j for j in pending if j.parent not in frames]
        if len(rest) == len(pending):
            break                                   # links not connected to the root
        for joint in (j for j in pending if j.parent in frames):
            p_xyz, p_q = frames[joint.parent]
            xyz, q = joint_transform(joint, positions.get(joint.name, 0.0))
            offset = rotate(p_q, xyz)
            frames[joint.child] = (tuple(a + b for a, b in zip(p_xyz, offset)),
                                   _quaternion_multiply(p_q, q))
        pending = rest
    return {link: xyz for link, (xyz, _) in frames.items()}
