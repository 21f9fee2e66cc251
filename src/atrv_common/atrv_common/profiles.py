"""The robot and the objects it opens, as config/robot.yaml and config/doors.yaml describe them.

The one reader of both files: the kinematics (door_opening_behavior) and the simulator
(atrv_sim) build their models from these dataclasses, so a door's radius or the arm's length
exists only in the file. Both files are ROS params files (one `ros__parameters` section, nested
keys); every field is required and checked here, with the field's name in the error.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from atrv_common.config_files import config_file

DOOR, DRAWER = 'door', 'drawer'
HINGE_SIDES = ('right', 'left')
OPENS_TOWARD = ('pull', 'push')
SUCCESS_CRITERIA = {DOOR: ('clearance', 'angle'), DRAWER: ('travel_fraction',)}


@dataclass(frozen=True)
class ObjectProfile:
    """One door or drawer of doors.yaml (each field is described there, SI units).

    The fields of the other kind (a drawer's `radius_m`, a door's `travel_m`) are None.
    """

    name: str
    kind: str
    knob_m: float
    hinge_side: str
    opens_toward: str
    mass_kg: float
    damping: float
    closer_stiffness: float
    handle_height_m: float
    success_criterion: str
    success_clearance_m: float
    success_angle_rad: float
    success_travel_fraction: float
    radius_m: float | None = None
    stop_angle_rad: float | None = None
    leaf_width_m: float | None = None
    leaf_height_m: float | None = None
    leaf_thickness_m: float | None = None
    travel_m: float | None = None
    front_width_m: float | None = None
    front_height_m: float | None = None
    front_thickness_m: float | None = None
    course_correction: bool = False


@dataclass(frozen=True)
class RobotGeometry:
    """robot.yaml: the arm (a, h, its theta4 axis on base_link) and the base's footprint box."""

    arm_length_m: float
    hand_length_m: float
    grasp_height_m: float
    mount_x_m: float
    mount_y_m: float
    mount_z_m: float
    footprint_length_m: float
    footprint_width_m: float
    height_m: float


def _check(low: float, high: float = math.inf, *, low_open: bool = True):
    def ok(value: float) -> bool:
        return (value > low if low_open else value >= low) and value <= high
    return ok


_POSITIVE = _check(0.0)
_NOT_NEGATIVE = _check(0.0, low_open=False)
_ANY = _check(-math.inf)
_ANGLE = _check(0.0, math.pi)

# (field, check, rule for the message) of each number, by the kinds that have it.
_COMMON_NUMBERS = (
    ('knob_m', _NOT_NEGATIVE, '>= 0'), ('mass_kg', _POSITIVE, '> 0'),
    ('damping', _NOT_NEGATIVE, '>= 0'), ('closer_stiffness', _NOT_NEGATIVE, '>= 0'),
    ('handle_height_m', _POSITIVE, '> 0'), ('success_clearance_m', _POSITIVE, '> 0'),
    ('success_angle_rad', _ANGLE, 'in (0, pi]'),
    ('success_travel_fraction', _check(0.0, 1.0), 'in (0, 1]'))
_KIND_NUMBERS = {
    DOOR: (('radius_m', _POSITIVE, '> 0'), ('stop_angle_rad', _ANGLE, 'in (0, pi]'),
           ('leaf_width_m', _POSITIVE, '> 0'), ('leaf_height_m', _POSITIVE, '> 0'),
           ('leaf_thickness_m', _POSITIVE, '> 0')),
    DRAWER: (('travel_m', _POSITIVE, '> 0'), ('front_width_m', _POSITIVE, '> 0'),
             ('front_height_m', _POSITIVE, '> 0'), ('front_thickness_m', _POSITIVE, '> 0')),
}
_WORDS = (('hinge_side', HINGE_SIDES), ('opens_toward', OPENS_TOWARD))
_FLAGS = ('course_correction',)

_ROBOT_NUMBERS = {
    'arm': (('arm_length_m', _POSITIVE, '> 0'), ('hand_length_m', _POSITIVE, '> 0'),
            ('grasp_height_m', _POSITIVE, '> 0'), ('mount_x_m', _ANY, 'finite'),
            ('mount_y_m', _ANY, 'finite'), ('mount_z_m', _POSITIVE, '> 0')),
    'base': (('footprint_length_m', _POSITIVE, '> 0'), ('footprint_width_m', _POSITIVE, '> 0'),
             ('height_m', _POSITIVE, '> 0')),
}


def read_sections(path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """Node name (as the file spells it) -> its `ros__parameters`, for every section of a
    params file."""
    import yaml  # only the readers need it

    with open(path, encoding='utf-8') as fh:
        doc = yaml.safe_load(fh) or {}
    if not isinstance(doc, dict):
        raise ValueError(f'{path}: not a params file (a mapping of node sections)')
    return {str(name): dict(sec.get('ros__parameters') or {}) for name, sec in doc.items()
            if isinstance(sec, dict)}


def read_node_parameters(path: str | os.PathLike[str], section: str) -> dict[str, Any]:
    """The `ros__parameters` of one node's section (`name:` or `/name:`) of a params file."""
    sections = read_sections(path)
    params = sections.get(section, sections.get(f'/{section}'))
    if not params:
        raise ValueError(f'{path}: no {section} section with ros__parameters')
    return params


def read_ros_parameters(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The `ros__parameters` mapping of a params file with one section (e.g. `/**:`)."""
    import yaml  # only the readers need it

    with open(path, encoding='utf-8') as fh:
        doc = yaml.safe_load(fh) or {}
    if isinstance(doc, dict):
        for section in doc.values():
            if isinstance(section, dict) and 'ros__parameters' in section:
                params = section['ros__parameters']
                if not isinstance(params, dict):
                    raise ValueError(f'{path}: ros__parameters must be a mapping')
                return params
    raise ValueError(f'{path}: no ros__parameters section')


def _number(where: str, values: Mapping[str, Any], key: str) -> float:
    value = values[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise ValueError(f'{where}.{key} must be a finite number, got {value!r}')
    return float(value)


def profile_from_mapping(name: str, values: Mapping[str, Any]) -> ObjectProfile:
    """One checked ObjectProfile from its mapping in doors.yaml."""
    kind = values.get('kind')
    if kind not in _KIND_NUMBERS:
        raise ValueError(f'{name}.kind must be door or drawer, got {kind!r}')
    numbers = _COMMON_NUMBERS + _KIND_NUMBERS[kind]
    known = ({'kind', 'success_criterion', *_FLAGS} | {k for k, _ in _WORDS}
             | {k for k, _, _ in numbers})
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f'{name}.{unknown[0]} is not a field of a {kind} profile')
    out: dict[str, Any] = {'name': name, 'kind': kind}
    for key, ok, rule in numbers:
        if key in values:
            out[key] = _number(name, values, key)
            if not ok(out[key]):
                raise ValueError(f'{name}.{key} must be {rule}, got {values[key]!r}')
    for key, choices in (*_WORDS, ('success_criterion', SUCCESS_CRITERIA[kind])):
        if key in values:
            if values[key] not in choices:
                raise ValueError(f'{name}.{key} must be one of {", ".join(choices)} for a '
                                 f'{kind}, got {values[key]!r}')
            out[key] = values[key]
    for key in _FLAGS:
        if key in values:
            if not isinstance(values[key], bool):
                raise ValueError(f'{name}.{key} must be true or false, got {values[key]!r}')
            out[key] = values[key]
    missing = [k for k in known if k not in out]
    if missing:
        raise ValueError(f'{name}.{sorted(missing)[0]} is required')
    if kind == DRAWER and out['course_correction']:
        raise ValueError(f'{name}.course_correction must be false for a drawer: its slide '
                         f'is straight, there is no course to correct')
    if kind == DOOR:
        if out['leaf_width_m'] < out['radius_m']:
            raise ValueError(f'{name}.leaf_width_m must be >= radius_m')
        if out['success_criterion'] == 'clearance' \
                and out['radius_m'] <= out['success_clearance_m']:
            raise ValueError(f'{name}.success_criterion: radius {out["radius_m"]} m cannot give '
                             f'a {out["success_clearance_m"]} m clearance; use angle')
    return ObjectProfile(**out)


def load_objects(path: str | os.PathLike[str] | None = None) -> dict[str, ObjectProfile]:
    """The profiles of doors.yaml (`path`, default the installed one), by name, in order."""
    source = config_file('doors.yaml', path)
    params = read_ros_parameters(source)
    names = params.get('object_names')
    if not isinstance(names, list) or not names:
        raise ValueError(f'{source}: object_names must list the profiles')
    out = {}
    for name in names:
        values = params.get(name)
        if not isinstance(values, dict):
            raise ValueError(f'{source}: profile {name!r} missing')
        out[name] = profile_from_mapping(name, values)
    return out


def load_object(name: str, path: str | os.PathLike[str] | None = None) -> ObjectProfile:
    """One profile of doors.yaml; an unknown name is an error listing the known ones."""
    objects = load_objects(path)
    if name not in objects:
        raise ValueError(f"no object profile '{name}' (known: {', '.join(objects)})")
    return objects[name]


def load_robot_geometry(path: str | os.PathLike[str] | None = None) -> RobotGeometry:
    """robot.yaml (`path`, default the installed one) as a RobotGeometry."""
    source = config_file('robot.yaml', path)
    params = read_ros_parameters(source)
    out: dict[str, float] = {}
    for group, numbers in _ROBOT_NUMBERS.items():
        values = params.get(group)
        if not isinstance(values, dict):
            raise ValueError(f'{source}: {group} must be a mapping')
        unknown = sorted(set(values) - {k for k, _, _ in numbers})
        if unknown:
            raise ValueError(f'{source}: {group}.{unknown[0]} is not a robot.yaml field')
        for key, ok, rule in numbers:
            if key not in values:
                raise ValueError(f'{source}: {group}.{key} is required')
            out[key] = _number(group, values, key)
            if not ok(out[key]):
                raise ValueError(f'{source}: {group}.{key} must be {rule}, got {values[key]!r}')
    return RobotGeometry(**out)


def robot_parameters(geometry: RobotGeometry) -> dict[str, dict[str, float]]:
    """`ros__parameters` of a robot.yaml that loads as `geometry` (for tools that read the file,
    such as xacro, given a geometry built in memory)."""
    return {group: {key: getattr(geometry, key) for key, _, _ in numbers}
            for group, numbers in _ROBOT_NUMBERS.items()}
