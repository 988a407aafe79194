"""Node parameters: one declaration per parameter, shared by every runtime.

The rclpy runtime turns each :class:`ParameterSpec` into ``declare_parameter(name, default,
ParameterDescriptor(...))``; the built-in DDS runtime and offline replay read the same ROS 2
params files (``node_name: ros__parameters: ...``, ``/**`` wildcard) and ``-p name:=value``
overrides. :func:`resolve` validates everything in one place, so an invalid value stops every
runtime at start with the same message naming the parameter.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence


class ParameterError(ValueError):
    """An invalid node parameter; ``name`` is the full dotted parameter name."""

    def __init__(self, name: str, message: str):
        super().__init__(f"parameter '{name}': {message}")
        self.name = name


class ParamsFileWarning(UserWarning):
    """A params file section that looks meant for a node but matches none (a misspelled node
    name: rcl ignores such a section without a word)."""


@dataclass(frozen=True)
class ParameterSpec:
    """Declaration of one ROS 2 parameter.

    ``default`` fixes the type (bool, int, float, str, or a list of one of these; an empty list
    needs ``list_type``). ``minimum``/``maximum`` bound numbers (inclusive), ``choices`` bounds
    strings.
    """

    name: str
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None
    list_type: type | None = None
    #: the nodes read every value once, at start: a read-only parameter makes ``ros2 param
    #: set`` refuse a later change ("Trying to set a read-only parameter") instead of answering
    #: success for a value no node applies (overrides at start still apply, rclpy node.py:822)
    read_only: bool = True

    @property
    def element_type(self) -> type | None:
        if isinstance(self.default, list):
            if self.list_type is not None:
                return self.list_type
            if self.default:
                return type(self.default[0])
            raise TypeError(f"{self.name}: empty list default needs list_type")
        return None


def _coerce(spec: ParameterSpec, value: Any) -> Any:
    name = spec.name
    if isinstance(spec.default, list):
        if isinstance(value, tuple):
            value = list(value)
        if not isinstance(value, list):
            raise ParameterError(name, f"expected a list, got {value!r}")
        etype = spec.element_type
        return [_coerce_scalar(name, etype, v) for v in value]
    return _coerce_scalar(name, type(spec.default), value)


def _coerce_scalar(name: str, typ: type | None, value: Any) -> Any:
    if typ is bool:
        if isinstance(value, bool):
            return value
        raise ParameterError(name, f"expected true/false, got {value!r}")
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(name, f"expected an integer, got {value!r}")
        return int(value)
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(name, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(name, f"must be finite, got {value!r}")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ParameterError(name, f"expected a string, got {value!r}")
        return value
    raise ParameterError(name, f"unsupported parameter type {typ}")


def _check_bounds(spec: ParameterSpec, value: Any) -> None:
    values = value if isinstance(value, list) else [value]
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if spec.minimum is not None and v < spec.minimum:
                raise ParameterError(
                    spec.name, f"{v!r} is below the allowed range [{spec.minimum}, {spec.maximum}]"
                )
            if spec.maximum is not None and v > spec.maximum:
                raise ParameterError(
                    spec.name, f"{v!r} is above the allowed range [{spec.minimum}, {spec.maximum}]"
                )
        if spec.choices is not None and isinstance(v, str) and v not in spec.choices:
            raise ParameterError(spec.name, f"{v!r} is not one of {list(spec.choices)}")


def resolve(specs: Sequence[ParameterSpec], values: Mapping[str, Any],
            *, allow_unknown: Iterable[str] = ("use_sim_time",)) -> dict[str, Any]:
    """Defaults overlaid with ``values`` (flat dotted names), type-checked and range-checked.

    Unknown names raise :class:`ParameterError` (a typo must not be silently ignored), except
    the ROS-wide ones in ``allow_unknown``.
    """
    known = {s.name: s for s in specs}
    allowed = set(allow_unknown)
    for name in values:
        if name not in known and name not in allowed:
            close = [k for k in known if k.split(".")[-1] == name.split(".")[-1]]
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ParameterError(name, f"unknown parameter{hint}")
    out: dict[str, Any] = {}
    for spec in specs:
        value = _coerce(spec, values.get(spec.name, spec.default))
        _check_bounds(spec, value)
        out[spec.name] = value
    return out


def check_ros_types(specs: Sequence[ParameterSpec], values: Mapping[str, Any]) -> None:
    """Raise :class:`ParameterError` for an integer given to a floating-point parameter (or in
    a floating-point array), as rclpy does: ROS 2 parameters are statically typed, ``1`` in a
    params file or after ``-p`` is an INTEGER and rclpy refuses it for a DOUBLE. The built-in
    runtime, ``payload-id identify``, ``simulate`` and ``replay`` call this on the values of
    params files and command lines, so a file they accept also starts the node under ROS 2;
    :func:`resolve` alone (Python callers) accepts ints for floats."""
    known = {s.name: s for s in specs}
    for name, value in values.items():
        spec = known.get(name)
        if spec is None:
            continue
        typ = spec.element_type if isinstance(spec.default, list) else type(spec.default)
        items = value if isinstance(value, (list, tuple)) else [value]
        if typ is float and any(isinstance(v, int) and not isinstance(v, bool) for v in items):
            raise ParameterError(name, f"{value!r} is an integer, the parameter a double: ROS 2 "
                                       "parameters are statically typed, write floats with a "
                                       "decimal point (1.0, not 1; [1.0, 2.5], not [1, 2.5])")


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested params-file mapping -> flat dotted names (ROS 2 convention)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out
