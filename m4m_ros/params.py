"""ROS parameters declared one to one from the fields of a frozen core options dataclass.

`declare_options` declares a parameter per field (named ``prefix + field``) with a
``ParameterDescriptor``; `options_from_params` builds the dataclass back from the current
values. A parameter change is accepted only if the dataclass accepts it: an on-set-parameters
callback builds the options with the new values and, if ``__post_init__`` raises, rejects the
change with that message as the reason.

Convention (nothing else is parsed):

- **Description**: the field's entry in the class docstring's Google ``Attributes:`` section
  (where the units and bounds are stated), or ``metadata['description']``
  (`m4m_core.options.option_fields`).
- **Ranges**: the bounds declared with `m4m_core.options.bound` (``min``, ``max``, in the
  field's unit) become the descriptor's ``floating_point_range`` (float fields) or
  ``integer_range`` (int fields), so ``ros2 param describe`` shows them and rclpy rejects values
  outside them. Descriptor ranges are inclusive: an exclusive integer bound becomes the next
  integer inside it; an exclusive float bound stays the range's end, and the dataclass rejects
  the end value itself, so the reason names the field and its bound (``... must be > 0 s``)
  rather than the next representable float (5e-324). Bounds on a tuple field's elements give
  no descriptor range (rclpy has none for arrays); the dataclass still checks them. Example::

      time_budget: float = field(default=60.0, metadata=bound(unit='s', min=0.0, max=600.0))

- **Read-only**: field metadata ``read_only: True`` (for settings a node reads only at start).
- **Types**: ``bool``, ``int``, ``float``, ``str``, an `enum.Enum` (a string parameter holding
  the member's value), a ``Literal`` of strings (a string parameter; other values are rejected
  with the choices named) and tuples of ``bool``/``int``/``float``/``str`` (array parameters).
  An empty tuple default declares an unset parameter of the array type.
- **Left out**: ``exclude`` names fields that are not parameters of this node (per-request
  values such as a time budget, or nested options another node owns); they keep their defaults.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import typing
from collections.abc import Collection, Mapping
from typing import Any, Literal, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from m4m_core.options import Bound, option_fields

T = TypeVar('T')

_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1

_SCALAR_TYPES: Mapping[type, Parameter.Type] = {
    bool: Parameter.Type.BOOL,
    int: Parameter.Type.INTEGER,
    float: Parameter.Type.DOUBLE,
    str: Parameter.Type.STRING,
}
_ARRAY_TYPES: Mapping[type, Parameter.Type] = {
    bool: Parameter.Type.BOOL_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
    float: Parameter.Type.DOUBLE_ARRAY,
    str: Parameter.Type.STRING_ARRAY,
}


@dataclasses.dataclass(frozen=True, slots=True)
class _FieldSpec:
    """How one dataclass field maps onto a parameter."""

    field: str
    parameter: str
    kind: Parameter.Type
    element: type
    enum_type: type[enum.Enum] | None
    is_array: bool
    choices: tuple[str, ...] = ()

    def to_parameter_value(self, value: Any) -> Any:
        """The field value as a parameter value."""
        if self.enum_type is not None:
            return value.value
        if self.is_array:
            return [self.element(v) for v in value]
        return self.element(value)

    def from_parameter_value(self, value: Any) -> Any:
        """The parameter value as a field value (``ValueError`` for a bad enum value)."""
        if self.enum_type is not None:
            try:
                return self.enum_type(value)
            except ValueError:
                choices = [m.value for m in self.enum_type]
                msg = f'{self.parameter}: {value!r} is not one of {choices}'
                raise ValueError(msg) from None
        if self.choices and value not in self.choices:
            msg = f'{self.parameter}: {value!r} is not one of {list(self.choices)}'
            raise ValueError(msg)
        if self.is_array:
            return tuple(value)
        return value


def _spec(options_cls: type, field: dataclasses.Field[Any], hint: Any, prefix: str) -> _FieldSpec:
    name = prefix + field.name
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return _FieldSpec(field.name, name, Parameter.Type.STRING, str, hint, is_array=False)
    if isinstance(hint, type) and hint in _SCALAR_TYPES:
        return _FieldSpec(field.name, name, _SCALAR_TYPES[hint], hint, None, is_array=False)
    if origin is Literal and all(isinstance(a, str) for a in typing.get_args(hint)):
        choices = tuple(typing.get_args(hint))
        return _FieldSpec(field.name, name, Parameter.Type.STRING, str, None, False, choices)
    if origin is tuple:
        elements = {a for a in typing.get_args(hint) if a is not Ellipsis}
        if len(elements) == 1 and (element := elements.pop()) in _ARRAY_TYPES:
            return _FieldSpec(field.name, name, _ARRAY_TYPES[element], element, None, True)
    msg = (
        f'{options_cls.__name__}.{field.name}: type {hint} cannot be a ROS parameter (use bool, '
        'int, float, str, an Enum, a Literal of strings or a tuple of one of bool, int, float, '
        'str; or leave it out with exclude)'
    )
    raise TypeError(msg)


def _specs(options_cls: type, prefix: str, exclude: Collection[str]) -> list[_FieldSpec]:
    if not (dataclasses.is_dataclass(options_cls) and isinstance(options_cls, type)):
        msg = f'{options_cls!r} is not a dataclass type'
        raise TypeError(msg)
    fields = [f for f in dataclasses.fields(options_cls) if f.init]
    unknown = sorted(set(exclude) - {f.name for f in fields})
    if unknown:
        msg = f'{options_cls.__name__} has no fields {unknown} to exclude'
        raise TypeError(msg)
    module = sys.modules.get(options_cls.__module__)
    hints = typing.get_type_hints(options_cls, vars(module) if module else None)
    return [_spec(options_cls, f, hints[f.name], prefix) for f in fields if f.name not in exclude]


def _descriptor(
    spec: _FieldSpec, field: dataclasses.Field[Any], rule: Bound, description: str
) -> ParameterDescriptor:
    if spec.enum_type is not None:
        description += f' One of {[m.value for m in spec.enum_type]}.'
    elif spec.choices:
        description += f' One of {list(spec.choices)}.'
    descriptor = ParameterDescriptor(name=spec.parameter, type=spec.kind.value)
    descriptor.description = description
    descriptor.read_only = bool(field.metadata.get('read_only', False))
    low, high = rule.min, rule.max
    if (low is None and high is None) or spec.is_array:
        return descriptor  # rclpy has no ranges for arrays: the dataclass checks each element
    if spec.kind is Parameter.Type.DOUBLE:
        descriptor.floating_point_range = [
            FloatingPointRange(
                from_value=float(low if low is not None else -sys.float_info.max),
                to_value=float(high if high is not None else sys.float_info.max),
                step=0.0,
            )
        ]
    elif spec.kind is Parameter.Type.INTEGER:
        from_value, to_value = _INT64_MIN, _INT64_MAX
        if low is not None:
            from_value = math.floor(low) + 1 if rule.min_exclusive else math.ceil(low)
        if high is not None:
            to_value = math.ceil(high) - 1 if rule.max_exclusive else math.floor(high)
        descriptor.integer_range = [IntegerRange(from_value=from_value, to_value=to_value, step=0)]
    else:
        msg = f'{spec.parameter}: min/max metadata needs an int or float field'
        raise TypeError(msg)
    return descriptor


def _default(field: dataclasses.Field[Any]) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    msg = f'field {field.name} needs a default to become a ROS parameter'
    raise TypeError(msg)


def declare_options(
    node: Node, options_cls: type[T], prefix: str = '', exclude: Collection[str] = ()
) -> T:
    """Declare one parameter per field of ``options_cls`` and validate changes against it.

    Args:
        node: the node.
        options_cls: a frozen dataclass type whose fields all have defaults.
        prefix: prepended to every parameter name, e.g. ``'constraints.'``.
        exclude: fields that get no parameter and keep their defaults.

    Returns:
        The options built from the declared values (defaults, overridden by parameter files
        and ``-p name:=value``).

    Raises:
        TypeError: for a field type that cannot be a parameter, a missing default, or an
            excluded name that is not a field.
        ValueError: if the overridden values are rejected by the dataclass, or a string is not
            one of a ``Literal`` field's choices.
        rclpy.exceptions.InvalidParameterValueException: for a value outside a declared range.
    """
    fields = {f.field.name: f for f in option_fields(options_cls)}
    specs = _specs(options_cls, prefix, exclude)
    for spec in specs:
        option = fields[spec.field]
        value = spec.to_parameter_value(_default(option.field))
        if spec.is_array and not value:
            value = spec.kind
        descriptor = _descriptor(spec, option.field, option.bound, option.description)
        node.declare_parameter(spec.parameter, value, descriptor)
    by_parameter = {s.parameter: s for s in specs}

    def check(parameters: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in by_parameter}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            _build(node, options_cls, specs, changes)
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    options = _build(node, options_cls, specs, {})
    node.add_on_set_parameters_callback(check)
    return options


def _build(
    node: Node, options_cls: type[T], specs: list[_FieldSpec], changes: Mapping[str, Any]
) -> T:
    values: dict[str, Any] = {}
    for spec in specs:
        if spec.parameter in changes:
            raw = changes[spec.parameter]
        else:
            parameter = node.get_parameter(spec.parameter)
            if parameter.type_ is Parameter.Type.NOT_SET:
                continue
            raw = parameter.value
        values[spec.field] = spec.from_parameter_value(raw)
    return options_cls(**values)


def options_from_params(
    node: Node, options_cls: type[T], prefix: str = '', exclude: Collection[str] = ()
) -> T:
    """The options built from the node's current parameter values (see `declare_options`).

    Raises:
        ValueError: if the dataclass rejects the values.
    """
    return _build(node, options_cls, _specs(options_cls, prefix, exclude), {})
