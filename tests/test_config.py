"""The one configuration layer (stitchsim.config) and the structured InputError."""

from __future__ import annotations

import math
import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from stitchsim.config import (
    check_count,
    check_dataclass,
    check_number,
    read_dataclass,
    setting,
)
from stitchsim.errors import InputError


@dataclass(frozen=True)
class Example:
    length_mm: float = setting(gt=0)
    count: int = setting(3, ge=1, le=10)
    ratio: float = setting(0.5, gt=0.0, le=1.0)
    angle_rad: float = setting(math.pi, ge=math.pi, lt=2 * math.pi, range_text="[pi, 2 pi)")
    mode: str = setting("fast", choices=("fast", "slow"))
    enabled: bool = setting(False)
    label: str | None = setting(None, nonempty=True)
    offset_mm: tuple[float, float] = setting((0.0, 0.0), ge=-5.0, le=5.0)


def error(table, prefix="example") -> InputError:
    with pytest.raises(InputError) as info:
        read_dataclass(Example, table, "in.toml", prefix)
    return info.value


def test_reads_by_the_fields_types_and_defaults():
    e = read_dataclass(Example, {"length_mm": 2, "offset_mm": [1, -2], "label": "x"}, "in.toml",
                       "example")
    assert e == Example(2.0, offset_mm=(1.0, -2.0), label="x")
    assert isinstance(e.length_mm, float) and isinstance(e.offset_mm[0], float)


@pytest.mark.parametrize("table, field, problem", [
    ({}, "example.length_mm", "missing (required)"),
    ({"length_mm": 1, "lenght": 2}, "example.lenght",
     "unknown field (expected one of: length_mm, count, ratio, angle_rad, mode, enabled, label, "
     "offset_mm)"),
    ({"length_mm": "1"}, "example.length_mm", "must be a number, got '1'"),
    ({"length_mm": True}, "example.length_mm", "must be a number, got True"),
    ({"length_mm": float("nan")}, "example.length_mm", "must be finite, got nan"),
    ({"length_mm": float("inf")}, "example.length_mm", "must be finite, got inf"),
    ({"length_mm": 0}, "example.length_mm", "must be > 0, got 0.0"),
    ({"length_mm": 1, "count": 2.0}, "example.count", "must be an integer, got 2.0"),
    ({"length_mm": 1, "count": 0}, "example.count", "must be in [1, 10], got 0"),
    ({"length_mm": 1, "ratio": 0.0}, "example.ratio", "must be in (0, 1], got 0.0"),
    ({"length_mm": 1, "angle_rad": 3.0}, "example.angle_rad", "must be in [pi, 2 pi), got 3.0"),
    ({"length_mm": 1, "mode": "medium"}, "example.mode",
     "must be one of fast, slow, got 'medium'"),
    ({"length_mm": 1, "enabled": 1}, "example.enabled", "must be true or false, got 1"),
    ({"length_mm": 1, "label": " "}, "example.label", "must be a non-empty string, got ' '"),
    ({"length_mm": 1, "offset_mm": [1]}, "example.offset_mm", "must be 2 numbers, got [1]"),
    ({"length_mm": 1, "offset_mm": [1, 9]}, "example.offset_mm",
     "each component must be finite and in [-5, 5], got [1.0, 9.0]"),
])
def test_each_problem_is_one_line_with_the_field_path(table, field, problem):
    exc = error(table)
    assert (exc.source, exc.field, exc.problem) == ("in.toml", field, problem)
    assert str(exc) == f"in.toml: {field}: {problem}"


def test_not_a_table():
    assert str(error([1])) == "in.toml: example: must be a table ([example]), got [1]"


def test_instances_made_in_code_are_checked_alike():
    check_dataclass(Example(1.0), "code", "example")
    with pytest.raises(InputError, match=r"^code: example.ratio: must be in \(0, 1\], got 2"):
        check_dataclass(Example(1.0, ratio=2.0), "code", "example")
    with pytest.raises(InputError, match="must be finite"):
        check_dataclass(Example(float("nan")), "code", "example")


def test_numbers_and_counts():
    assert check_number(3, "f", "x", gt=0) == 3.0
    assert check_number(3, "f", "x", integer=True, ge=0) == 3
    assert check_number(np.int64(3), "f", "x", integer=True) == 3  # numpy scalars count
    assert check_number(np.float32(0.5), "f", "x", le=1) == 0.5
    with pytest.raises(InputError, match="must be an integer, got True"):
        check_number(True, "f", "x", integer=True)
    with pytest.raises(InputError, match=r"^--noise-mm: must be finite, got nan$"):
        check_number(float("nan"), "--noise-mm", None, ge=0)
    with pytest.raises(InputError, match=r"^f: n: 1,000,001 samples exceeds the limit of 1,000"):
        check_count(1_000_001, 1_000, "f", "n", "samples")


def test_input_error_keeps_its_parts_and_its_old_one_line_form():
    exc = InputError("run_plan", "noise_mm", "must be >= 0, got -1.0")
    assert str(exc) == "run_plan: noise_mm: must be >= 0, got -1.0"
    assert isinstance(exc, ValueError)
    again = pickle.loads(pickle.dumps(exc))
    assert (again.source, again.field, again.problem) == (exc.source, exc.field, exc.problem)
    whole = InputError("a.toml: file not found")
    assert str(whole) == "a.toml: file not found" and whole.source is None
    assert str(InputError("a.toml", None, "file not found")) == "a.toml: file not found"
