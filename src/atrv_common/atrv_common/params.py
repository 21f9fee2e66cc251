"""Typed parameter specifications, validated without ROS.

Every node declares its parameters from one list of `ParamSpec`s; the same list validates a
params file in a unit test and builds the rclpy descriptors in the node. A bad value is reported
as a `ParameterError` naming the parameter, so a wrong params file fails `configure` with a message
that says which line to fix.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

_TYPES = {
    'bool': bool,
    'int': int,
    'double': float,
    'string': str,
    'double_array': list,
    'int_array': list,
    'string_array': list,
}


class ParameterError(ValueError):
    """A parameter value is missing, of the wrong type, out of range, or unknown."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"parameter '{name}': {reason}")
        self.name = name
        self.reason = reason


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: name, ROS type name, default, and its admissible values."""

    name: str
    type: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    choices: Sequence[Any] = field(default_factory=tuple)
    read_only: bool = True
    # a string parameter whose words include numbers or true/false (`theta3_0`: auto or rad):
    # ROS types a command-line value by its look (`:=0.5` a double, `:=true` a bool), and
    # this takes it as the text written; elsewhere (a device path) a number stays an error
    typed_as_text: bool = False

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise ValueError(f'{self.name}: unknown parameter type {self.type!r}')

    def check(self, value: Any) -> Any:
        """Return `value` coerced to the spec's type, or raise ParameterError."""
        value = _coerce(self, value)
        items = value if self.type.endswith('_array') else [value]
        for item in items:
            if isinstance(item, float) and not math.isfinite(item):
                raise ParameterError(self.name, f'must be finite, got {item}')
            if self.min is not None and item < self.min:
                raise ParameterError(self.name, f'{item} is below the minimum {self.min}')
            if self.max is not None and item > self.max:
                raise ParameterError(self.name, f'{item} is above the maximum {self.max}')
            if self.choices and item not in self.choices:
                raise ParameterError(
                    self.name, f'{item!r} is not one of {", ".join(map(repr, self.choices))}')
        return value


def _coerce(spec: ParamSpec, value: Any) -> Any:
    kind = spec.type
    if kind == 'bool':
        if isinstance(value, bool):
            return value
    elif kind == 'int':
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif kind == 'double':
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif kind == 'string':
        if isinstance(value, str):
            return value
        if spec.typed_as_text and isinstance(value, bool):
            return 'true' if value else 'false'
        if spec.typed_as_text and isinstance(value, (int, float)):
            return repr(value)
    else:
        if isinstance(value, (list, tuple)):
            inner = kind.removesuffix('_array')
            sub = ParamSpec(spec.name, inner, None, spec.description)
            return [_coerce(sub, v) for v in value]
    raise ParameterError(spec.name, f'expected {kind}, got {type(value).__name__} {value!r}')


def validate(specs: Iterable[ParamSpec], values: Mapping[str, Any],
             allow_unknown: bool = False) -> dict[str, Any]:
    """Merge `values` over the defaults of `specs` and check every one.

    Unknown names are an error unless `allow_unknown`: a typo in a params file must not be
    silently ignored, because the default it leaves in place may be unsafe.
    """
    specs = list(specs)
    known = {s.name for s in specs}
    if not allow_unknown:
        for name in sorted(values):
            if name not in known and not name.startswith('use_sim_time'):
                raise ParameterError(name, 'unknown parameter (not declared by this node)')
    out: dict[str, Any] = {}
    for spec in specs:
        out[spec.name] = spec.check(values.get(spec.name, spec.default))
    return out
