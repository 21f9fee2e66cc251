"""Declare a node's `ParamSpec`s on an rclpy node and read them back validated."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from atrv_common.params import ParamSpec, validate

_ROS_TYPES = {
    'bool': Parameter.Type.BOOL,
    'int': Parameter.Type.INTEGER,
    'double': Parameter.Type.DOUBLE,
    'string': Parameter.Type.STRING,
    'double_array': Parameter.Type.DOUBLE_ARRAY,
    'int_array': Parameter.Type.INTEGER_ARRAY,
    'string_array': Parameter.Type.STRING_ARRAY,
}


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    desc = ParameterDescriptor(
        name=spec.name,
        type=_ROS_TYPES[spec.type].value,
        description=spec.description,
        read_only=spec.read_only,
        dynamic_typing=False,
    )
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(map(str, spec.choices))
    if spec.type == 'double' and (spec.min is not None or spec.max is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.min if spec.min is not None else -1e308),
            to_value=float(spec.max if spec.max is not None else 1e308), step=0.0)]
    if spec.type == 'int' and (spec.min is not None or spec.max is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(spec.min if spec.min is not None else -(2**63)),
            to_value=int(spec.max if spec.max is not None else 2**63 - 1), step=0)]
    return desc


def declare_params(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on `node` and return the validated values.

    The overrides (params file, --ros-args -p) are checked against the specs before anything is
    declared, so an out-of-range, mistyped or unknown parameter becomes a ParameterError naming
    it instead of rclpy's generic exception or, for a typo, silence.
    """
    specs = list(specs)
    overrides = {k: v.value for k, v in getattr(node, '_parameter_overrides', {}).items()}
    values = validate(specs, {**{s.name: s.default for s in specs}, **overrides})
    for spec in specs:
        value = values[spec.name]
        if isinstance(value, list) and not value:
            value = _ROS_TYPES[spec.type]
        node.declare_parameter(spec.name, value, _descriptor(spec), ignore_override=True)
    return values
