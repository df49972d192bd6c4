"""Bounds on the fields of frozen options dataclasses, declared once in the field metadata.

Each bounded field states its bound once, with `bound` building the metadata dict::

    @dataclass(frozen=True, slots=True)
    class M4MOptions:
        budget: float = field(default=120.0, metadata=bound(unit='s', min=0.0, min_exclusive=True))

        def __post_init__(self) -> None:
            check_options(self)

`check_options` raises `OptionsError` naming the class, the field, the value, the bound and
the unit (``M4MOptions.budget must be > 0 s, got -1.0``). `option_fields` hands the same
bounds, with each field's description, to other readers (the ROS parameter descriptors of
`m4m_ros.params`).

Metadata keys (all optional):

- ``unit``: the field's unit, shown in messages (``'m'``, ``'rad'``, ``'s'``).
- ``min``, ``max``: inclusive bounds, unless ``min_exclusive`` / ``max_exclusive`` is set.
- ``finite``: a float value must be finite (default ``True``; set ``False`` for fields where
  ``math.inf`` means "no limit"). Applies to fields with any bound key.
- ``choices``: the allowed values; derived from a ``Literal[...]`` annotation when not given.
- ``length``: the exact length of a tuple; ``min_length``: its least length.
- ``description``: overrides the field's entry in the class docstring's ``Attributes:``.

For a tuple field, ``min``, ``max``, ``finite`` and ``choices`` apply to every element.
Checks that relate several fields (or elements) cannot be stated per field; classes keep
those in ``__post_init__`` after `check_options`.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import sys
import typing
from collections.abc import Iterator, Sequence
from typing import Any, Literal

from m4m_core.errors import OptionsError

_KEYS = frozenset(
    (
        'unit',
        'min',
        'max',
        'min_exclusive',
        'max_exclusive',
        'finite',
        'choices',
        'length',
        'min_length',
    )
)


def bound(
    *,
    unit: str = '',
    min: float | None = None,
    max: float | None = None,
    min_exclusive: bool = False,
    max_exclusive: bool = False,
    finite: bool = True,
    choices: Sequence[object] | None = None,
    length: int | None = None,
    min_length: int | None = None,
    description: str | None = None,
) -> dict[str, Any]:
    """The field metadata declaring a field's bounds (see the module docstring for the keys).

    Returns:
        A dict holding the keys that were given (``finite`` always).

    Raises:
        TypeError: for an exclusive flag without its bound.
    """
    if (min_exclusive and min is None) or (max_exclusive and max is None):
        msg = 'min_exclusive / max_exclusive need min / max'
        raise TypeError(msg)
    metadata: dict[str, Any] = {'finite': finite}
    given = {
        'unit': unit or None,
        'min': min,
        'max': max,
        'min_exclusive': min_exclusive or None,
        'max_exclusive': max_exclusive or None,
        'choices': tuple(choices) if choices is not None else None,
        'length': length,
        'min_length': min_length,
        'description': description,
    }
    metadata.update({key: value for key, value in given.items() if value is not None})
    return metadata


@dataclasses.dataclass(frozen=True, slots=True)
class Bound:
    """The bounds of one field, read from its metadata (and a ``Literal`` annotation).

    Attributes:
        unit: the field's unit, ``''`` if none.
        min: the lower bound, ``None`` if none.
        max: the upper bound, ``None`` if none.
        min_exclusive: whether ``min`` itself is rejected.
        max_exclusive: whether ``max`` itself is rejected.
        finite: whether float values must be finite.
        choices: the allowed values, ``None`` for any.
        length: a tuple's exact length, ``None`` for any.
        min_length: a tuple's least length, ``None`` for any.
    """

    unit: str = ''
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    finite: bool = True
    choices: tuple[object, ...] | None = None
    length: int | None = None
    min_length: int | None = None

    @property
    def is_bounded(self) -> bool:
        """Whether ``min`` or ``max`` is set."""
        return self.min is not None or self.max is not None

    def describe(self) -> str:
        """The numeric bound in words, e.g. ``'> 0 s'`` or ``'in (0, 1]'``."""
        unit = f' {self.unit}' if self.unit else ''
        low, high = self.min, self.max
        if low is not None and high is not None:
            left = '(' if self.min_exclusive else '['
            right = ')' if self.max_exclusive else ']'
            return f'in {left}{_number(low)}, {_number(high)}{right}{unit}'
        if low is not None:
            return f'{">" if self.min_exclusive else ">="} {_number(low)}{unit}'
        if high is not None:
            return f'{"<" if self.max_exclusive else "<="} {_number(high)}{unit}'
        return f'unbounded{unit}'

    def violation(self, value: object) -> str | None:
        """What is wrong with one scalar ``value`` (``None`` if nothing)."""
        if self.choices is not None and value not in self.choices:
            return f'must be one of {list(self.choices)}'
        if isinstance(value, bool) or not isinstance(value, int | float):
            return None
        within = f' and {self.describe()}' if self.is_bounded else ''
        if math.isnan(value):
            return f'must be a number{within}'
        if self.finite and math.isinf(value):
            return f'must be finite{within}'
        low, high = self.min, self.max
        below = low is not None and not (value > low if self.min_exclusive else value >= low)
        above = high is not None and not (value < high if self.max_exclusive else value <= high)
        if below or above:
            return f'must be {self.describe()}'
        return None


@dataclasses.dataclass(frozen=True, slots=True)
class OptionField:
    """One field of an options dataclass with its bounds and description.

    Attributes:
        field: the dataclass field.
        bound: its bounds (an unbounded `Bound` if its metadata declares none).
        description: its ``metadata['description']``, else its docstring entry, else ``''``.
    """

    field: dataclasses.Field[Any]
    bound: Bound
    description: str


def field_docs(options_cls: type) -> dict[str, str]:
    """Per field, its text in the class docstring's ``Attributes:`` section (one line)."""
    doc = inspect.cleandoc(options_cls.__doc__ or '')
    docs: dict[str, list[str]] = {}
    current: list[str] | None = None
    inside = False
    for line in doc.splitlines():
        if line.strip() == 'Attributes:':
            inside = True
            continue
        if not inside:
            continue
        if line and not line.startswith(' '):
            break
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        name, sep, text = stripped.partition(':')
        if indent == 4 and sep and name.isidentifier():
            current = docs.setdefault(name, [text.strip()])
        elif current is not None and stripped:
            current.append(stripped)
    return {name: ' '.join(parts) for name, parts in docs.items()}


def option_fields(options_cls: type) -> Iterator[OptionField]:
    """The init fields of a dataclass type with their bounds and descriptions.

    Raises:
        TypeError: if ``options_cls`` is not a dataclass type.
    """
    if not (dataclasses.is_dataclass(options_cls) and isinstance(options_cls, type)):
        msg = f'{options_cls!r} is not a dataclass type'
        raise TypeError(msg)
    docs = field_docs(options_cls)
    bounds = dict(_bounds(options_cls))
    for field in dataclasses.fields(options_cls):
        if field.init:
            description = str(field.metadata.get('description', docs.get(field.name, '')))
            yield OptionField(field, bounds.get(field.name, Bound()), description)


def check_options(instance: object) -> None:
    """Check every field of a dataclass instance against the bounds in its metadata.

    Call it from ``__post_init__``. Fields without bound metadata or a ``Literal`` annotation
    are not checked.

    Raises:
        OptionsError: naming the class, the field, the bound and the value, for the first
            field (in declaration order) outside its bound.
    """
    cls = type(instance)
    for name, rule in _bounds(cls):
        value = getattr(instance, name)
        label = f'{cls.__name__}.{name}'
        if isinstance(value, tuple):
            if rule.length is not None and len(value) != rule.length:
                msg = f'{label} must have {rule.length} elements, got {value!r}'
                raise OptionsError(msg)
            if rule.min_length is not None and len(value) < rule.min_length:
                msg = f'{label} must have at least {rule.min_length} elements, got {value!r}'
                raise OptionsError(msg)
            for index, element in enumerate(value):
                if (problem := rule.violation(element)) is not None:
                    msg = f'{label}[{index}] {problem}, got {element!r} (in {value!r})'
                    raise OptionsError(msg)
        elif (problem := rule.violation(value)) is not None:
            msg = f'{label} {problem}, got {value!r}'
            raise OptionsError(msg)


_CACHE: dict[type, tuple[tuple[str, Bound], ...]] = {}


def _bounds(cls: type) -> tuple[tuple[str, Bound], ...]:
    """Per bounded field of ``cls`` (in declaration order), its `Bound`; computed once."""
    cached = _CACHE.get(cls)
    if cached is None:
        cached = _CACHE[cls] = tuple(_read_bounds(cls))
    return cached


def _read_bounds(cls: type) -> Iterator[tuple[str, Bound]]:
    if not dataclasses.is_dataclass(cls):
        return
    hints = _hints(cls)
    for field in dataclasses.fields(cls):
        metadata = dict(field.metadata)
        keys = {key: metadata[key] for key in _KEYS if key in metadata}
        if 'choices' not in keys and field.name in hints:
            choices = _literal_choices(hints[field.name])
            if choices is not None:
                keys['choices'] = choices
        if keys:
            if keys.get('choices') is not None:
                keys['choices'] = tuple(keys['choices'])
            yield field.name, Bound(**keys)


def _hints(cls: type) -> dict[str, Any]:
    """The resolved annotations of ``cls``; field by field if some name cannot be resolved."""
    module = sys.modules.get(cls.__module__)
    namespace = dict(vars(module)) if module else {}
    try:
        return typing.get_type_hints(cls, namespace)
    except NameError:  # an annotation names an import made only for type checking
        hints: dict[str, Any] = {}
        for field in dataclasses.fields(cls):
            try:
                hints[field.name] = (
                    eval(field.type, namespace) if isinstance(field.type, str) else field.type
                )
            except NameError:
                continue
        return hints


def _literal_choices(hint: Any) -> tuple[object, ...] | None:
    """The values of a ``Literal`` (or a tuple of one), ``None`` for other types."""
    if typing.get_origin(hint) is tuple:
        elements = {a for a in typing.get_args(hint) if a is not Ellipsis}
        hint = elements.pop() if len(elements) == 1 else None
    if typing.get_origin(hint) is Literal:
        return tuple(typing.get_args(hint))
    return None


def _number(value: float) -> str:
    """A bound as written in source: ``0`` for ``0.0``, else the shortest repr."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)
