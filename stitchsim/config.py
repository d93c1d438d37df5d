"""One configuration layer: TOML tables into frozen dataclasses, and the checks of numbers.

Scenario sections (``stitchsim.scenario``), the ``[robot]`` table (``stitchsim.robot.config``),
sweep specs (``stitchsim.sweep.spec``), render settings and every number the command line
takes are read and checked by the functions here, so one bad value reads the same wherever
it comes from: an ``InputError`` whose one line is ``SOURCE: FIELD: PROBLEM``, e.g.
``scenarios/x.toml: tissue.height_mm: must be > 0, got -3.0``.

Choice: an in-house helper, not pydantic. The frozen dataclasses (``TissueSpec``,
``RobotConfig``, ...) already are the typed values every module passes around; pydantic
would add a dependency and a second model class per section (or turn the dataclasses into
pydantic ones, with its coercions and its multi-line error texts to undo). What we need is
small: read a table by the fields' types and defaults, refuse unknown and missing fields,
require finite numbers, check ranges and choices, and name the field path.

A dataclass declares its checks with ``setting``::

    @dataclass(frozen=True)
    class TissueSpec:
        width_mm: float = setting(gt=0)                 # required (no default), > 0
        material: str = setting("neo-hookean", choices=MATERIALS)
        dilation_factor: float = setting(1.5, gt=1.0, le=4.0)

``read_dataclass(TissueSpec, table, source, "tissue")`` builds one from a parsed TOML table;
``check_dataclass(spec, source, "tissue")`` checks an instance made in code (e.g. by
``dataclasses.replace``). Types come from the annotations: ``bool``, ``int``, ``float``,
``str``, ``X | None`` (None: the default; TOML has no null) and ``tuple[float, ...]`` of a
fixed length (the default's). Integers are accepted for float fields (``30`` -> ``30.0``),
booleans never count as numbers.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from stitchsim.errors import InputError

T = TypeVar("T")

_METADATA_KEY = "stitchsim.config"


def _fmt(bound: float) -> str:
    return f"{bound:.6g}"


@dataclass(frozen=True)
class Rule:
    """The checks of one value (numbers: finite always, then the bounds; strings: choices).

    Attributes:
        gt, ge, lt, le: bounds (value > gt, >= ge, < lt, <= le); None: no bound.
        choices: the accepted strings (or other values), None: any.
        nonempty: strings must not be empty or blank.
        range_text: how the range is written in messages (default from the bounds), e.g.
            ``"[pi, 2 pi)"``.
        what: what a value must be, for type errors of compound values
            (``"3 numbers [x_t, y_t, n_t] in mm"``).
    """

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[Any, ...] | None = None
    nonempty: bool = False
    range_text: str | None = None
    what: str | None = None

    @property
    def has_bounds(self) -> bool:
        """True if any of gt, ge, lt, le is set."""
        return any(b is not None for b in (self.gt, self.ge, self.lt, self.le))

    def describe_range(self) -> str:
        """``> 0``, ``>= 0``, ``<= 5``, ``in (0, 0.5]``, ... (empty without bounds)."""
        if self.range_text:
            return f"in {self.range_text}"
        low = (self.gt, "(") if self.gt is not None else (self.ge, "[")
        high = (self.lt, ")") if self.lt is not None else (self.le, "]")
        if low[0] is not None and high[0] is not None:
            return f"in {low[1]}{_fmt(low[0])}, {_fmt(high[0])}{high[1]}"
        if low[0] is not None:
            return f"{'>' if low[1] == '(' else '>='} {_fmt(low[0])}"
        if high[0] is not None:
            return f"{'<' if high[1] == ')' else '<='} {_fmt(high[0])}"
        return ""

    def out_of_range(self, value: float) -> bool:
        """True if a (finite) number breaks a bound."""
        return ((self.gt is not None and not value > self.gt)
                or (self.ge is not None and not value >= self.ge)
                or (self.lt is not None and not value < self.lt)
                or (self.le is not None and not value <= self.le))


def setting(default: Any = dataclasses.MISSING, *, gt: float | None = None,
            ge: float | None = None, lt: float | None = None, le: float | None = None,
            choices: Iterable[Any] | None = None, nonempty: bool = False,
            range_text: str | None = None, what: str | None = None,
            default_factory: Callable[[], Any] | Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its checks (see ``Rule``); no default: a required field.

    Args:
        default: the field's default; left out (and no ``default_factory``): required.
        gt, ge, lt, le: bounds of a number (or of each component of a tuple), in the
            field's unit; None: no bound.
        choices: the accepted values; None: any.
        nonempty: a string must not be empty or blank.
        range_text: how the range is written in messages.
        what: what a compound value must be, for type errors.
        default_factory: makes the default (``dataclasses.field``'s).

    Returns:
        A ``dataclasses.field`` carrying the ``Rule`` in its metadata.
    """
    rule = Rule(gt, ge, lt, le, None if choices is None else tuple(choices), nonempty,
                range_text, what)
    return dataclasses.field(default=default, default_factory=default_factory,
                             metadata={_METADATA_KEY: rule})


def rule_of(f: dataclasses.Field) -> Rule:
    """The checks declared on a dataclass field (an empty Rule if none)."""
    return f.metadata.get(_METADATA_KEY, Rule())


def _join(prefix: str | None, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _is_number(value: Any) -> bool:
    """A real number that is not a bool (numpy scalars included)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


# --------------------------------------------------------------- single values
def check_number(value: Any, source: str | None, field: str | None, *,
                 gt: float | None = None, ge: float | None = None, lt: float | None = None,
                 le: float | None = None, integer: bool = False,
                 range_text: str | None = None) -> Any:
    """``value`` as a finite float (or int with ``integer``) within the bounds, else an
    InputError naming ``source`` and ``field`` (e.g. ``run_plan: noise_mm: must be >= 0,
    got nan``).

    Args:
        value: the value to check (a bool is not a number).
        source: where the value came from (file, function or option), named in messages.
        field: the field or parameter name, named in messages.
        gt, ge, lt, le: bounds (value > gt, >= ge, < lt, <= le), in the value's unit;
            None: no bound.
        integer: require an integer (returned as int).
        range_text: how the range is written in the message.

    Returns:
        The value as float (int with ``integer``).

    Raises:
        InputError: not a number (an integer), not finite, or out of the bounds.
    """
    return _check_number(value, source, field, Rule(gt, ge, lt, le, range_text=range_text),
                         integer)


def _check_number(value: Any, source: str | None, field: str | None, rule: Rule,
                  integer: bool) -> Any:
    if integer:
        if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
            raise InputError(source, field, f"must be an integer, got {value!r}")
        value = int(value)
    else:
        if not _is_number(value):
            raise InputError(source, field, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise InputError(source, field, f"must be finite, got {value!r}")
    if rule.out_of_range(value):
        raise InputError(source, field, f"must be {rule.describe_range()}, got {value!r}")
    return value


def check_choice(value: Any, source: str | None, field: str | None,
                 choices: Sequence[Any]) -> Any:
    """``value`` if it is one of ``choices``, else an InputError listing them.

    Args:
        value: the value to check.
        source: where the value came from (file, function or option), named in messages.
        field: the field or parameter name, named in messages.
        choices: the accepted values.

    Returns:
        ``value``, unchanged.

    Raises:
        InputError: ``value`` is not one of ``choices``.
    """
    if value not in choices:
        raise InputError(source, field, f"must be one of {', '.join(map(str, choices))}, "
                         f"got {value!r}")
    return value


def check_text(value: Any, source: str | None, field: str | None, *,
               nonempty: bool = True) -> str:
    """``value`` if it is a string (non-blank with ``nonempty``), else an InputError.

    Args:
        value: the value to check.
        source: where the value came from (file, function or option), named in messages.
        field: the field or parameter name, named in messages.
        nonempty: refuse an empty or blank string.

    Returns:
        ``value``, unchanged.

    Raises:
        InputError: not a string, or blank with ``nonempty``.
    """
    if not isinstance(value, str):
        raise InputError(source, field, f"must be a string, got {value!r}")
    if nonempty and not value.strip():
        raise InputError(source, field, f"must be a non-empty string, got {value!r}")
    return value


def check_count(count: int, limit: int, source: str | None, field: str | None,
                what: str) -> int:
    """InputError if ``count`` (of variants, samples, particles, ...) exceeds ``limit``.

    Args:
        count: how many there are.
        limit: how many are allowed.
        source: where the value came from (file, function or option), named in messages.
        field: the field or parameter name, named in messages.
        what: what is counted, in the message ("variants", ...).

    Returns:
        ``count``, unchanged.

    Raises:
        InputError: ``count`` > ``limit``.
    """
    if count > limit:
        raise InputError(source, field, f"{count:,} {what} exceeds the limit of {limit:,}")
    return count


def check_keys(table: Mapping[str, Any], known: Iterable[str], source: str | None,
               prefix: str | None = None) -> None:
    """InputError for the first key of ``table`` not in ``known`` (listing the known ones).

    Args:
        table: the parsed table.
        known: the accepted keys.
        source: where the table came from, named in messages.
        prefix: the table's dotted name, prefixed to the key in messages.

    Raises:
        InputError: a key of ``table`` is not in ``known``.
    """
    known = list(known)
    for key in table:
        if key not in known:
            raise InputError(source, _join(prefix, key),
                             f"unknown field (expected one of: {', '.join(known)})")


def check_table(table: Any, source: str | None, name: str) -> dict[str, Any]:
    """``table`` if it is a TOML table (dict), else an InputError ``must be a table``.

    Args:
        table: the parsed value.
        source: where it came from, named in messages.
        name: the table's name, named in messages.

    Returns:
        ``table``, unchanged.

    Raises:
        InputError: ``table`` is not a dict.
    """
    if not isinstance(table, dict):
        raise InputError(source, name, f"must be a table ([{name}]), got {table!r}")
    return table


# ------------------------------------------------------------------ dataclasses
def _kind(annotation: Any) -> tuple[Any, bool]:
    """(the base type, whether None is allowed) of a field annotation."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        optional = len(args) < len(typing.get_args(annotation))
        if len(args) == 1:
            return args[0], optional
        return annotation, optional
    return annotation, False


def _coerce(value: Any, annotation: Any, rule: Rule, default: Any, source: str | None,
            name: str) -> Any:
    """Type-check one value read from a table against its field's annotation."""
    kind, _ = _kind(annotation)
    if kind is bool:
        if not isinstance(value, bool):
            raise InputError(source, name, f"must be true or false, got {value!r}")
        return value
    if kind is int:
        return _check_number(value, source, name, Rule(), integer=True)
    if kind is float:
        return _check_number(value, source, name, Rule(), integer=False)
    if kind is str:
        return check_text(value, source, name, nonempty=rule.nonempty)
    if typing.get_origin(kind) is tuple:
        args = typing.get_args(kind)
        length = len(default) if isinstance(default, tuple) else (
            None if len(args) == 2 and args[1] is Ellipsis else len(args))
        what = rule.what or (f"{length} numbers" if length else "a list of numbers")
        if (not isinstance(value, list | tuple) or (length is not None and len(value) != length)
                or not all(_is_number(v) for v in value)):
            raise InputError(source, name, f"must be {what}, got {value!r}")
        return tuple(float(v) for v in value)
    return value


def check_value(value: Any, rule: Rule, source: str | None, name: str) -> None:
    """The declared checks of one field value (finite numbers, bounds, choices).

    Args:
        value: the field's value; None passes (an optional field left at None).
        rule: the field's ``Rule``; a tuple of numbers is checked component by component.
        source: where the value came from, named in messages.
        name: the field's dotted name, named in messages.

    Raises:
        InputError: a number not finite or out of range, a value not among the choices,
            or a blank string where ``nonempty``.
    """
    if value is None:
        return
    if isinstance(value, tuple) and all(_is_number(v) for v in value):
        for v in value:
            if not math.isfinite(v) or rule.out_of_range(v):
                text = rule.describe_range()
                raise InputError(source, name, "each component must be finite"
                                 + (f" and {text}" if text else "") + f", got {list(value)!r}")
        return
    if _is_number(value):
        if isinstance(value, float) and not math.isfinite(value):
            raise InputError(source, name, f"must be finite, got {value!r}")
        if rule.out_of_range(value):
            raise InputError(source, name, f"must be {rule.describe_range()}, got {value!r}")
    if rule.choices is not None:
        check_choice(value, source, name, rule.choices)
    if rule.nonempty and isinstance(value, str) and not value.strip():
        raise InputError(source, name, f"must be a non-empty string, got {value!r}")


def check_dataclass(obj: Any, source: str | None, prefix: str | None = None) -> None:
    """Check every field of a dataclass instance against its declared ``setting`` rules.

    Args:
        obj: the dataclass instance.
        source: where it came from, named in messages.
        prefix: its dotted name (``"tissue"``), prefixed to field names in messages.

    Raises:
        InputError: the first field that breaks its rule (``check_value``).
    """
    for f in dataclasses.fields(obj):
        check_value(getattr(obj, f.name), rule_of(f), source, _join(prefix, f.name))


def field_names(cls: type) -> list[str]:
    """The fields of a dataclass, in declaration order."""
    return [f.name for f in dataclasses.fields(cls)]


def read_dataclass(cls: type[T], table: Any, source: str | None, prefix: str | None = None,
                   *, convert: Mapping[str, Callable[[Any, str], Any]] | None = None,
                   fill: Mapping[str, Any] | None = None) -> T:
    """Build and check a ``cls`` from a parsed TOML table.

    Args:
        cls: a dataclass whose fields declare their checks with ``setting``.
        table: the parsed table; unknown keys are errors (listing the fields), fields
            without a default are required, the others take their defaults.
        source: the file (or other input) named in messages.
        prefix: the table's dotted name (``"tissue"``), prefixed to field names.
        convert: field -> function(value, dotted name) that replaces the generic type
            check for that field (e.g. a path resolved against the file's folder).
        fill: values for fields the table leaves out, instead of the defaults (e.g. a
            needle preset's radius).

    Returns:
        The checked ``cls`` instance.

    Raises:
        InputError: not a table, an unknown or missing field, a value of the wrong type
            or out of its range (naming the dotted field).
    """
    table = check_table(table, source, prefix or "<top>")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    check_keys(table, fields, source, prefix)
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        dotted = _join(prefix, name)
        if name in table:
            raw = table[name]
            if convert and name in convert:
                values[name] = convert[name](raw, dotted)
            else:
                default = f.default if f.default is not dataclasses.MISSING else None
                values[name] = _coerce(raw, hints[name], rule_of(f), default, source, dotted)
        elif fill and name in fill:
            values[name] = fill[name]
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise InputError(source, dotted, "missing (required)")
    obj = cls(**values)
    check_dataclass(obj, source, prefix)
    return obj
