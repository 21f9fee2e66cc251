"""The arm's kinematic chain read from the URDF text, for a model built from the description
(the simulator's arm) rather than from the lengths again. Plain XML, no URDF library."""

from __future__ import annotations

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
