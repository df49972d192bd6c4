"""Options bounds declared once in field metadata: `m4m_core.options`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import pytest

from m4m_core.errors import M4MError, OptionsError
from m4m_core.options import Bound, bound, check_options, option_fields

_Shape = Literal['box', 'cylinder']


@dataclass(frozen=True, slots=True)
class _Options:
    """Bounded toy options.

    Attributes:
        budget: planning time, seconds (> 0).
        fraction: a share in (0, 1].
        count: at least 1.
        limit: metres, unbounded above (inf allowed).
        kind: how to check.
        shape: a choice through a type alias.
        home: three joint positions, rad.
        pitches: at least one angle in [0, π/2] rad.
    """

    budget: float = field(default=120.0, metadata=bound(unit='s', min=0.0, min_exclusive=True))
    fraction: float = field(default=0.5, metadata=bound(min=0.0, max=1.0, min_exclusive=True))
    count: int = field(default=3, metadata=bound(min=1))
    limit: float = field(default=math.inf, metadata=bound(unit='m', min=0.0, finite=False))
    kind: Literal['exact', 'sphere'] = 'exact'
    shape: _Shape = 'box'
    home: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=bound(unit='rad', length=3))
    pitches: tuple[float, ...] = field(
        default=(0.5,),
        metadata=bound(unit='rad', min=0.0, max=math.pi / 2, min_length=1, description='Tilts.'),
    )

    def __post_init__(self) -> None:
        check_options(self)


@dataclass(frozen=True, slots=True)
class _Plain:
    step: float = -1.0
    name: str = 'x'

    def __post_init__(self) -> None:
        check_options(self)


@pytest.mark.parametrize(
    ('changes', 'message'),
    [
        ({'budget': -1.0}, '_Options.budget must be > 0 s, got -1.0'),
        ({'budget': 0.0}, '_Options.budget must be > 0 s, got 0.0'),
        ({'budget': math.nan}, '_Options.budget must be a number and > 0 s, got nan'),
        ({'budget': math.inf}, '_Options.budget must be finite and > 0 s, got inf'),
        ({'fraction': 0.0}, r'_Options.fraction must be in \(0, 1\], got 0.0'),
        ({'fraction': 1.5}, r'_Options.fraction must be in \(0, 1\], got 1.5'),
        ({'count': 0}, '_Options.count must be >= 1, got 0'),
        ({'limit': -0.5}, '_Options.limit must be >= 0 m, got -0.5'),
        ({'limit': math.nan}, '_Options.limit must be a number and >= 0 m, got nan'),
        ({'kind': 'box'}, r"_Options.kind must be one of \['exact', 'sphere'\], got 'box'"),
        ({'shape': 'disc'}, r"_Options.shape must be one of \['box', 'cylinder'\], got 'disc'"),
        ({'home': (0.0, 0.0)}, r'_Options.home must have 3 elements, got \(0.0, 0.0\)'),
        ({'home': (0.0, math.nan, 0.0)}, r'_Options.home\[1\] must be a number, got nan'),
        ({'pitches': ()}, r'_Options.pitches must have at least 1 elements, got \(\)'),
        (
            {'pitches': (0.1, 2.0)},
            r'_Options.pitches\[1\] must be in \[0, 1.5707963267948966\] rad, got 2.0',
        ),
    ],
)
def test_values_outside_the_declared_bounds_are_rejected_by_name(
    changes: dict[str, object], message: str
) -> None:
    with pytest.raises(OptionsError, match=f'^{message}') as raised:
        _Options(**changes)  # type: ignore[arg-type]  # values of mixed types, per case
    assert isinstance(raised.value, ValueError)
    assert isinstance(raised.value, M4MError)


def test_values_on_and_inside_the_bounds_are_accepted() -> None:
    options = _Options(
        budget=1e-9, fraction=1.0, count=1, limit=0.0, kind='sphere', pitches=(0.0, math.pi / 2)
    )
    assert options.fraction == 1.0
    assert _Options(limit=math.inf).limit == math.inf  # finite=False lets inf through


def test_a_class_without_metadata_is_not_checked() -> None:
    assert _Plain(step=math.nan).name == 'x'
    assert all(f.bound == Bound() for f in option_fields(_Plain))


def test_option_fields_give_bounds_and_descriptions() -> None:
    fields = {f.field.name: f for f in option_fields(_Options)}
    assert fields['budget'].bound == Bound(unit='s', min=0.0, min_exclusive=True)
    assert fields['budget'].description == 'planning time, seconds (> 0).'
    assert fields['pitches'].description == 'Tilts.'  # the metadata wins over the docstring
    assert fields['kind'].bound.choices == ('exact', 'sphere')  # from the Literal
    assert fields['fraction'].bound.describe() == 'in (0, 1]'
    with pytest.raises(TypeError, match='not a dataclass type'):
        list(option_fields(int))


def test_an_exclusive_flag_needs_its_bound() -> None:
    with pytest.raises(TypeError, match='min_exclusive'):
        bound(min_exclusive=True)
