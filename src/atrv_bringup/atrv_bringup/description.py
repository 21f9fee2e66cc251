"""The one reader of config/bringup.yaml: which nodes a variant of the stack runs (ROS-free).

The launch files, the lifecycle manager (its `bringup_variant`) and `door_trials demo` all take
the node list, the params file and the lifecycle order from here, so the robot and the
simulated stack come up the same way. Every field is checked, with the node's name in the error.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from atrv_common.config_files import config_file

BRINGUP_FILE = 'bringup.yaml'
_NODE_KEYS = {'name', 'package', 'executable', 'lifecycle', 'variants', 'optional_in',
              'robot_description'}


class BringupError(ValueError):
    """bringup.yaml is malformed or names an unknown variant."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the bring-up; `name` is its node name (remapped with `__node`)."""

    name: str
    package: str
    executable: str
    lifecycle: bool = False
    optional: bool = False
    robot_description: str = ''    # '<package>/<path in its share>' for robot_state_publisher

    @property
    def fq_name(self) -> str:
        return '/' + self.name

    def robot_description_file(self, share_dir: Callable[[str], Path]) -> Path | None:
        """The URDF's path, given a package -> share directory lookup; None when it has none."""
        if not self.robot_description:
            return None
        package, _, rel = self.robot_description.partition('/')
        return Path(share_dir(package)) / rel


@dataclass(frozen=True)
class Bringup:
    """One variant: its params file (a name in share/atrv_bringup/config), its nodes in start
    order, and the lifecycle manager that comes up after them."""

    variant: str
    params_file: str
    nodes: tuple[NodeSpec, ...]
    manager: NodeSpec
    skipped: tuple[str, ...] = field(default=())    # optional nodes left out (not installed)

    @property
    def lifecycle_nodes(self) -> tuple[str, ...]:
        """The order the manager configures, then activates, them in."""
        return tuple(n.name for n in self.nodes if n.lifecycle)

    @property
    def all_nodes(self) -> tuple[NodeSpec, ...]:
        return (*self.nodes, self.manager)

    def installed(self, is_installed: Callable[[NodeSpec], bool]) -> Bringup:
        """Without the optional nodes `is_installed` says are missing."""
        keep = tuple(n for n in self.nodes if not n.optional or is_installed(n))
        gone = tuple(n.name for n in self.nodes if n not in keep)
        return replace(self, nodes=keep, skipped=self.skipped + gone)

    def overrides(self, manager_autostart: bool) -> dict[str, dict[str, Any]]:
        """Parameters the bring-up sets over the params file: the manager owns the lifecycle
        nodes' transitions, so they do not autostart, and it is told their order."""
        out: dict[str, dict[str, Any]] = {n: {'autostart': False} for n in self.lifecycle_nodes}
        out[self.manager.name] = {'node_names': list(self.lifecycle_nodes),
                                  'autostart': manager_autostart}
        return out


@dataclass(frozen=True)
class LaunchEntry:
    """What a launch file turns into one launch_ros Node action."""

    package: str
    executable: str
    name: str
    params_files: tuple[str, ...]
    parameters: Mapping[str, Any]
    robot_description: Path | None = None


def _bringup_doc(path: str | os.PathLike[str] | None) -> dict[str, Any]:
    doc = yaml.safe_load(config_file(BRINGUP_FILE, path).read_text()) or {}
    if not isinstance(doc, dict):
        raise BringupError(f'{BRINGUP_FILE}: expected a mapping at the top')
    return doc


def variant_names(path: str | os.PathLike[str] | None = None) -> tuple[str, ...]:
    return tuple((_bringup_doc(path).get('variants') or {}).keys())


def _node(entry: Any, where: str) -> dict[str, Any]:
    if not isinstance(entry, dict):
        raise BringupError(f'{where}: expected a mapping, got {entry!r}')
    unknown = set(entry) - _NODE_KEYS
    if unknown:
        raise BringupError(f'{where}: unknown field(s) {", ".join(sorted(unknown))}')
    for key in ('name', 'package', 'executable'):
        if not isinstance(entry.get(key), str) or not entry[key]:
            raise BringupError(f'{where}: {key!r} must be a non-empty string')
    for key in ('variants', 'optional_in'):
        value = entry.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise BringupError(f'{where}: {key!r} must be a list of variant names')
    if not isinstance(entry.get('lifecycle', False), bool):
        raise BringupError(f'{where}: lifecycle must be true or false')
    if not isinstance(entry.get('robot_description', ''), str) or \
            (entry.get('robot_description') and '/' not in entry['robot_description']):
        raise BringupError(f"{where}: robot_description must be '<package>/<path>'")
    return entry


def load_bringup(variant: str, path: str | os.PathLike[str] | None = None) -> Bringup:
    """The variant's bring-up from `path` (default: atrv_bringup's installed bringup.yaml)."""
    doc = _bringup_doc(path)
    variants = doc.get('variants') or {}
    if variant not in variants:
        raise BringupError(f'unknown bring-up variant {variant!r}; known: '
                           f'{", ".join(variants) or "none"}')
    params_file = (variants[variant] or {}).get('params_file')
    if not isinstance(params_file, str) or not params_file:
        raise BringupError(f'variant {variant!r}: params_file must name a file')
    nodes: list[NodeSpec] = []
    for i, raw in enumerate(doc.get('nodes') or []):
        entry = _node(raw, f'nodes[{i}]')
        for key in ('variants', 'optional_in'):
            bad = set(entry.get(key, [])) - set(variants)
            if bad:
                raise BringupError(f'node {entry["name"]}: {key} names unknown variant(s) '
                                   f'{", ".join(sorted(bad))}')
        if entry.get('variants') and variant not in entry['variants']:
            continue
        nodes.append(NodeSpec(entry['name'], entry['package'], entry['executable'],
                              lifecycle=entry.get('lifecycle', False),
                              optional=variant in entry.get('optional_in', []),
                              robot_description=entry.get('robot_description', '')))
    manager_entry = _node(doc.get('lifecycle_manager'), 'lifecycle_manager')
    manager = NodeSpec(manager_entry['name'], manager_entry['package'],
                       manager_entry['executable'])
    names = [n.name for n in (*nodes, manager)]
    doubled = sorted({n for n in names if names.count(n) > 1})
    if doubled:
        raise BringupError(f'variant {variant!r}: node name(s) used twice: {", ".join(doubled)}')
    if not any(n.lifecycle for n in nodes):
        raise BringupError(f'variant {variant!r}: no lifecycle node for the manager')
    return Bringup(variant, params_file, tuple(nodes), manager)


def launch_entries(bringup: Bringup, params_file: str, manager_autostart: bool,
                   share_dir: Callable[[str], Path]) -> list[LaunchEntry]:
    """One entry per node, the manager last: the params file, then the bring-up's overrides.
    robot_state_publisher reads no params file of ours; it gets its URDF's path."""
    overrides = bringup.overrides(manager_autostart)
    out = []
    for node in bringup.all_nodes:
        urdf = node.robot_description_file(share_dir)
        out.append(LaunchEntry(node.package, node.executable, node.name,
                               () if urdf is not None else (params_file,),
                               overrides.get(node.name, {}), urdf))
    return out


def robot_description_xml(urdf: Path, params_file: str | Path | None = None) -> str:
    """The URDF text robot_state_publisher takes as `robot_description`: our xacro is expanded
    by atrv_description with the arm driver's section of `params_file` (the joint limits);
    any other file is read as it is."""
    if urdf.suffix != '.xacro':
        return urdf.read_text()
    from atrv_description.urdf import robot_description
    return robot_description(driver_params=params_file)
