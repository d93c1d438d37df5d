"""Sweep specs: TOML -> a validated ``SweepSpec`` and its variants (one scenario x one planner).

All checking of a sweep spec happens here, once, before anything runs. Every problem is an
``InputError`` with one line ``FILE: FIELD: what is wrong``, e.g.
``scenarios/x_sweep.toml: axis.tissue.height_mm.values: empty (give at least one value)``.
Every variant's scenario is built and validated up front, so a value the scenario rejects
stops the sweep before the first run, naming the axis.

Layout (defaults in brackets)::

    base = "block_10x10.toml"          # scenario file, relative to this spec (required)
    description = "..."                # [""]
    combine = "product"                # ["product"]: every combination of the axes;
                                       # "zip": the i-th values of all axes together
    planners = ["none", "open-loop"]   # [["none"]] any of stitchsim.planning.runner.PLANS
    feasibility = false                # [false] run the robot feasibility check per variant
    samples = 16                       # Latin hypercube points (required with uniform axes)
    seed = 0                           # [0] Latin hypercube seed

    [[axis]]                           # one table per swept scenario field, in order
    field = "tissue.height_mm"         # dotted scenario field (units in the name)
    values = [100.0, 50.0, 40.0, 30.0] # a list ...

    [[axis]]
    field = "bite.centre_x_mm"
    start = 20.0                       # ... or `count` evenly spaced values from start to
    stop = 30.0                        # stop, both included ...
    count = 3

    [[axis]]
    field = "tissue.lam_MPa"
    uniform = [0.15, 0.25]             # ... or sampled in [lo, hi]

Uniform axes are sampled together: one Latin hypercube design (``scipy.stats.qmc``,
``seed``) of ``samples`` points in as many dimensions as there are uniform axes; point i
gives every uniform axis its i-th value. With ``combine = "product"`` that design counts
as one axis of ``samples`` points (so two uniform axes give ``samples`` pairs, not
``samples**2``); with ``"zip"`` every axis must have ``samples`` values.

A variant's id is the first 16 hex digits of the SHA-256 of the canonical JSON (sorted
keys, no spaces) of ``{"planner": ..., "scenario": ...}``, where the scenario is the
variant's ``Scenario.to_dict()`` without ``name`` and ``description`` (they do not change
the physics). It depends on the values the scenario holds (``30`` and ``30.0`` are the
same variant), not on the spec's wording, so it is stable across runs and machines.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stitchsim.config import (
    check_choice,
    check_count,
    check_keys,
    check_number,
    check_table,
    check_text,
)
from stitchsim.errors import InputError
from stitchsim.planning.names import PLANS
from stitchsim.scenario import (
    PRESET_FIELDS,
    Scenario,
    load_scenario,
    read_toml,
    scenario_from_dict,
)

COMBINE_MODES = ("product", "zip")
AXIS_KINDS = ("values", "range", "uniform")
SECTIONS = ("tissue", "needle", "bite", "solver", "robot")

_TOP_FIELDS = ("base", "description", "combine", "planners", "feasibility", "samples", "seed",
               "axis")
_AXIS_KEYS = ("field", "values", "start", "stop", "count", "uniform")
_RANGE_KEYS = ("start", "stop", "count")
#: Most variants a spec may expand to (axis values combined x planners, and the number of
#: values of one axis or Latin hypercube samples): every variant's scenario is built and
#: validated up front, and the results file gets one row per variant.
MAX_VARIANTS = 100_000
#: Significant digits kept of range values (so 0.1 .. 0.3 gives 0.2, not 0.19999999999999998).
_RANGE_DIGITS = 12


@dataclass(frozen=True)
class Axis:
    """One swept scenario field.

    Attributes:
        field: dotted scenario field, e.g. ``"tissue.height_mm"`` (units in the name).
        kind: ``"values"`` (a list), ``"range"`` (start/stop/count) or ``"uniform"``.
        values: the values in sweep order, as the scenario holds them (floats for real
            fields); for a uniform axis, the Latin hypercube samples.
    """

    field: str
    kind: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Variant:
    """One run of the sweep: a scenario (the base with the axis values set) and a planner.

    Attributes:
        variant_id: stable 16-hex-digit hash (see the module docstring).
        axis_values: swept field -> value, in axis order.
        planner: one of ``stitchsim.planning.runner.PLANS``.
        scenario: the variant's full scenario as a plain dict (``Scenario.to_dict()``); it
            is what travels to the worker, which rebuilds the Scenario from it.
    """

    variant_id: str
    axis_values: dict[str, Any]
    planner: str
    scenario: dict[str, Any]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec and its expanded, validated variants (in sweep order).

    Attributes:
        source: the spec file, as named in messages.
        base_path: the base scenario file.
        base: the base scenario.
        axes: the swept fields, in spec order.
        combine: "product" or "zip" (``COMBINE_MODES``).
        planners: the plans each scenario runs under (``PLANS``).
        feasibility: run the robot feasibility check per variant.
        samples: Latin hypercube points; None without uniform axes.
        seed: the Latin hypercube seed.
        description: free text.
        variants: every (scenario, planner) pair, in sweep order.
    """

    source: str
    base_path: Path
    base: Scenario
    axes: tuple[Axis, ...]
    combine: str
    planners: tuple[str, ...]
    feasibility: bool
    samples: int | None
    seed: int
    description: str
    variants: tuple[Variant, ...]

    @property
    def fields(self) -> tuple[str, ...]:
        """The swept scenario fields, in axis order."""
        return tuple(axis.field for axis in self.axes)


# --------------------------------------------------------------------- helpers
def _fail(source: str, name: str, what: str) -> InputError:
    return InputError(source, name, what)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def variant_id(scenario: dict[str, Any], planner: str) -> str:
    """Stable id of (scenario dict, planner): 16 hex digits of SHA-256 of canonical JSON.

    The ``[robot]`` arm file counts by its content (SHA-256 of its bytes, not of files it
    includes), not by its absolute path, so the same spec gives the same ids in any
    checkout on any machine, and an edited arm file gives new ones.

    Args:
        scenario: the variant's ``Scenario.to_dict()``; ``name`` and ``description`` are
            left out of the hash.
        planner: the plan name.

    Returns:
        16 lower-case hex digits.

    Raises:
        InputError: the ``[robot]`` arm file cannot be read.
    """
    physics = {k: v for k, v in scenario.items() if k not in ("name", "description")}
    robot = physics.get("robot")
    if isinstance(robot, dict) and robot.get("arm_file") is not None:
        path = Path(robot["arm_file"])
        try:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError as exc:
            raise InputError(f"{path}: robot.arm_file: cannot read it: "
                             f"{exc.strerror or exc}") from None
        physics["robot"] = {**{k: v for k, v in robot.items() if k != "arm_file"},
                            "arm_file_sha256": digest}
    text = json.dumps({"planner": planner, "scenario": physics}, sort_keys=True,
                      separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def sweepable_fields(base: Scenario) -> dict[str, Any]:
    """Dotted scenario field -> its value in ``base`` (the robot's defaults if it has none).

    Args:
        base: the base scenario.

    Returns:
        "section.field" -> value, over ``SECTIONS`` (the grasp is not sweepable).
    """
    from stitchsim.robot.config import RobotConfig

    out: dict[str, Any] = {}
    for section in SECTIONS:
        spec = getattr(base, section)
        if section == "robot" and spec is None:
            spec = RobotConfig()
        for f in dataclasses.fields(spec):
            out[f"{section}.{f.name}"] = getattr(spec, f.name)
    return out


def _with_values(base_dict: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """A deep copy of a scenario dict with dotted fields set.

    Setting ``needle.preset`` drops the base's needle radius, arc and wire diameter (unless
    ``values`` sets them too), so that the preset's geometry applies, as in a file that
    names the preset."""
    out = copy.deepcopy(base_dict)
    if "needle.preset" in values:
        for name in PRESET_FIELDS:
            if f"needle.{name}" not in values:
                out.get("needle", {}).pop(name, None)
    for dotted, value in values.items():
        section, _, name = dotted.partition(".")
        out.setdefault(section, {})[name] = value
    return out


def _held_value(scenario: Scenario, dotted: str) -> Any:
    """The value of a dotted field as the scenario holds it (lists for tuples)."""
    section, _, name = dotted.partition(".")
    value = getattr(getattr(scenario, section), name)
    return list(value) if isinstance(value, tuple) else value


class _ScenarioFactory:
    """Builds validated variant scenarios from the base; rejections name the spec field."""

    def __init__(self, base: Scenario, source: str):
        self.base_dict = base.to_dict()
        self.base_source = base.source
        self.source = source

    def build(self, values: dict[str, Any]) -> Scenario:
        """The base with ``values`` set; InputError (message without a file) if rejected."""
        data = _with_values(self.base_dict, values)
        try:
            return scenario_from_dict(data, self.source, default_name=self.base_dict["name"])
        except InputError as exc:
            raise InputError(None, exc.field, exc.problem) from None

    def check_value(self, axis_field: str, where: str, value: Any) -> Any:
        """Validate one axis value alone on the base; return it as the scenario holds it."""
        try:
            scenario = self.build({axis_field: value})
        except InputError as exc:
            raise _fail(self.source, where, f"{value!r} is rejected by the scenario: {exc}"
                        ) from None
        return _held_value(scenario, axis_field)


# ----------------------------------------------------------------------- axes
def _parse_axis(index: int, table: Any, known: dict[str, Any], seen: dict[str, int],
                factory: _ScenarioFactory) -> tuple[str, str, Any]:
    """Check one [[axis]] table; return (field, kind, raw) where raw is the list, the
    (start, stop, count) range or the (lo, hi) bounds."""
    source = factory.source
    label = f"axis[{index}]"
    if not isinstance(table, dict):
        raise _fail(source, label, "must be a table ([[axis]] with field = ... and values)")
    name = table.get("field")
    if name is None:
        raise _fail(source, f"{label}.field", "missing (the dotted scenario field to sweep, "
                    "e.g. \"tissue.height_mm\")")
    if not isinstance(name, str):
        raise _fail(source, f"{label}.field", f"must be a string, got {name!r}")
    if name not in known:
        section = name.partition(".")[0]
        if section not in SECTIONS:
            what = f"unknown scenario section {section!r} (expected one of: {', '.join(SECTIONS)})"
        else:
            names = [k.partition(".")[2] for k in known if k.startswith(section + ".")]
            what = f"unknown scenario field {name!r} (expected one of: {', '.join(names)})"
        raise _fail(source, f"{label}.field", what)
    if name in seen:
        raise _fail(source, f"{label}.field", f"{name} is already swept by axis[{seen[name]}]")
    seen[name] = index
    where = f"axis.{name}"
    for key in table:
        if key not in _AXIS_KEYS:
            raise _fail(source, f"{where}.{key}",
                        f"unknown field (expected one of: {', '.join(_AXIS_KEYS)})")
    given = [kind for kind, keys in (("values", ("values",)), ("range", _RANGE_KEYS),
                                     ("uniform", ("uniform",)))
             if any(k in table for k in keys)]
    if len(given) != 1:
        got = f" (got {' and '.join(given)})" if given else ""
        raise _fail(source, where, "give exactly one of values = [...], start/stop/count, or "
                    f"uniform = [lo, hi]{got}")
    kind = given[0]
    default = known[name]
    real = isinstance(default, float)
    integer = isinstance(default, int) and not isinstance(default, bool)
    if kind == "values":
        values = table["values"]
        if not isinstance(values, list):
            raise _fail(source, f"{where}.values", f"must be a list, got {values!r}")
        if not values:
            raise _fail(source, f"{where}.values", "empty (give at least one value)")
        check_count(len(values), MAX_VARIANTS, source, f"{where}.values", "values")
        return name, kind, values
    if kind == "range":
        for key in _RANGE_KEYS:
            if key not in table:
                raise _fail(source, f"{where}.{key}", "missing (a range needs start, stop and "
                            "count)")
        if not (real or integer):
            raise _fail(source, where, f"a range needs a numeric field; {name} is "
                        f"{type(default).__name__} (give values = [...])")
        for key in ("start", "stop"):
            if not _is_number(table[key]) or not math.isfinite(table[key]):
                raise _fail(source, f"{where}.{key}", f"must be a finite number, got "
                            f"{table[key]!r}")
        count = table["count"]
        if isinstance(count, bool) or not isinstance(count, int) or count < 2:
            raise _fail(source, f"{where}.count", f"must be an integer >= 2, got {count!r} "
                        "(for one value use values = [x])")
        check_count(count, MAX_VARIANTS, source, f"{where}.count", "values")
        return name, kind, (table["start"], table["stop"], count)
    bounds = table["uniform"]
    if not real:
        raise _fail(source, f"{where}.uniform", f"sampling needs a real-valued field; {name} "
                    f"is {type(default).__name__} (give values = [...])")
    if (not isinstance(bounds, list) or len(bounds) != 2
            or not all(_is_number(b) and math.isfinite(b) for b in bounds)):
        raise _fail(source, f"{where}.uniform", f"must be [lo, hi] (two finite numbers), got "
                    f"{bounds!r}")
    if not bounds[0] < bounds[1]:
        raise _fail(source, f"{where}.uniform", f"needs lo < hi, got {bounds!r}")
    return name, kind, (float(bounds[0]), float(bounds[1]))


def _range_values(source: str, where: str, start: float, stop: float, count: int,
                  integer: bool) -> list[Any]:
    values = [float(f"{v:.{_RANGE_DIGITS}g}") for v in np.linspace(start, stop, count)]
    if not integer:
        return values
    if any(abs(v - round(v)) > 1e-9 for v in values):
        raise _fail(source, where, f"the range gives non-integer values {values} for an "
                    "integer field")
    return [int(round(v)) for v in values]


def _checked_values(factory: _ScenarioFactory, name: str, where: str, raw: list[Any]
                    ) -> tuple[Any, ...]:
    """Each value validated alone on the base; duplicates (after coercion) are errors."""
    held = []
    for value in raw:
        v = factory.check_value(name, where, value)
        if v in held:
            same = "" if v == value and type(v) is type(value) else f" (as {v!r})"
            raise _fail(factory.source, where, f"{value!r} appears twice{same}")
        held.append(v)
    return tuple(held)


# ----------------------------------------------------------------------- spec
def sweep_spec_from_dict(data: dict[str, Any], source: str, base_dir: Path) -> SweepSpec:
    """Validate a parsed spec (``base`` is relative to ``base_dir``) and expand its variants.

    Args:
        data: the parsed spec (``read_toml``).
        source: the spec file, named in messages.
        base_dir: the folder a relative ``base`` is resolved against.

    Returns:
        The ``SweepSpec`` with every variant's scenario built and validated.

    Raises:
        InputError: the first problem of the spec, its base scenario or a variant's
            scenario (one line naming the file and the field).
    """
    check_table(data, source, "<top>")
    check_keys(data, _TOP_FIELDS, source)
    # base scenario
    if "base" not in data:
        raise _fail(source, "base", "missing (the scenario file to vary, relative to this spec)")
    if not isinstance(data["base"], str) or not data["base"].strip():
        raise _fail(source, "base", f"must be a file name, got {data['base']!r}")
    base_path = Path(data["base"])
    if not base_path.is_absolute():
        base_path = base_dir / base_path
    if not base_path.is_file():
        raise _fail(source, "base", f"file not found: {base_path}")
    base = load_scenario(base_path)  # errors inside it name that file and its field

    description = check_text(data.get("description", ""), source, "description",
                             nonempty=False)
    combine = check_choice(data.get("combine", "product"), source, "combine", COMBINE_MODES)
    planners = data.get("planners", ["none"])
    if not isinstance(planners, list) or not planners:
        raise _fail(source, "planners", f"must be a non-empty list of planners (from "
                    f"{', '.join(PLANS)}), got {planners!r}")
    for planner in planners:
        if planner not in PLANS:
            raise _fail(source, "planners", f"unknown planner {planner!r} (choose from "
                        f"{', '.join(PLANS)})")
        if planners.count(planner) > 1:
            raise _fail(source, "planners", f"{planner!r} appears twice")
    feasibility = data.get("feasibility", False)
    if not isinstance(feasibility, bool):
        raise _fail(source, "feasibility", f"must be true or false, got {feasibility!r}")
    seed = check_number(data.get("seed", 0), source, "seed", integer=True, ge=0)

    # axes
    tables = data.get("axis")
    if tables is None:
        raise _fail(source, "axis", "missing (give at least one [[axis]] table)")
    if not isinstance(tables, list) or not tables:
        raise _fail(source, "axis", "must be one or more [[axis]] tables")
    factory = _ScenarioFactory(base, source)
    known = sweepable_fields(base)
    seen: dict[str, int] = {}
    parsed = [_parse_axis(i, t, known, seen, factory) for i, t in enumerate(tables, start=1)]

    uniform = [p for p in parsed if p[1] == "uniform"]
    samples = data.get("samples")
    if uniform and samples is None:
        raise _fail(source, "samples", f"missing (axis.{uniform[0][0]} is sampled: give the "
                    "number of Latin hypercube points)")
    if not uniform and samples is not None:
        raise _fail(source, "samples", "only used with uniform axes (none given)")
    if not uniform and "seed" in data:
        raise _fail(source, "seed", "only used with uniform axes (none given)")
    if samples is not None:
        check_number(samples, source, "samples", integer=True, ge=1)
        check_count(samples, MAX_VARIANTS, source, "samples", "samples")
    design = None
    if uniform:
        from scipy.stats import qmc  # slow to import: only for sampled axes

        design = qmc.LatinHypercube(d=len(uniform), seed=seed).random(samples)

    axes: list[Axis] = []
    for name, kind, raw in parsed:
        where = f"axis.{name}"
        if kind == "values":
            values = _checked_values(factory, name, f"{where}.values", raw)
        elif kind == "range":
            integer = isinstance(known[name], int) and not isinstance(known[name], bool)
            listed = _range_values(source, where, *raw, integer=integer)
            values = _checked_values(factory, name, where, listed)
        else:
            column = [p[0] for p in uniform].index(name)
            lo, hi = raw
            samples_ = qmc.scale(design[:, column:column + 1], [lo], [hi])[:, 0]
            values = tuple(factory.check_value(name, f"{where}.uniform", float(v))
                           for v in samples_)
        axes.append(Axis(name, kind, values))

    blocks = ([len(a.values) for a in axes if a.kind != "uniform"] + ([samples] if uniform
              else []) if combine == "product" else [len(axes[0].values)])
    check_count(math.prod(blocks) * len(planners), MAX_VARIANTS, source, "axis",
                f"variants ({' x '.join(map(str, blocks))} scenarios x {len(planners)} "
                "planners)")
    points = _combine(source, combine, axes)
    variants: list[Variant] = []
    ids: dict[str, dict[str, Any]] = {}
    for point in points:
        try:
            scenario = factory.build(point)
        except InputError as exc:
            combo = ", ".join(f"{k} = {v!r}" for k, v in point.items())
            raise _fail(source, "axis", f"the combination {combo} is rejected by the "
                        f"scenario: {exc}") from None
        held = {k: _held_value(scenario, k) for k in point}
        scenario_dict = scenario.to_dict()
        for planner in planners:
            vid = variant_id(scenario_dict, planner)
            if vid in ids:
                raise _fail(source, "axis", f"two variants are the same scenario ({ids[vid]} "
                            f"and {held}): remove the duplicate values")
            ids[vid] = held
            variants.append(Variant(vid, held, planner, scenario_dict))
    return SweepSpec(source=source, base_path=base_path, base=base, axes=tuple(axes),
                     combine=combine, planners=tuple(planners), feasibility=feasibility,
                     samples=samples, seed=seed, description=description,
                     variants=tuple(variants))


def _count(axis: Axis) -> str:
    n = len(axis.values)
    return f"{n} value" if n == 1 else f"{n} values"


def _combine(source: str, combine: str, axes: list[Axis]) -> list[dict[str, Any]]:
    """The sweep's points (field -> value, in axis order) by product or zip."""
    if combine == "zip":
        first = axes[0]
        for axis in axes[1:]:
            if len(axis.values) != len(first.values):
                raise _fail(source, f"axis.{axis.field}", f"has {_count(axis)} but "
                            f"axis.{first.field} has {_count(first)} (combine = \"zip\" "
                            "needs axes of equal length)")
        return [dict(zip([a.field for a in axes], row, strict=True))
                for row in zip(*(a.values for a in axes), strict=True)]
    # product: the uniform axes form one joint block (their Latin hypercube points)
    blocks: list[list[dict[str, Any]]] = []
    sampled = [a for a in axes if a.kind == "uniform"]
    for axis in axes:
        if axis.kind != "uniform":
            blocks.append([{axis.field: v} for v in axis.values])
        elif axis is sampled[0]:
            blocks.append([{a.field: a.values[i] for a in sampled}
                           for i in range(len(axis.values))])
    order = [a.field for a in axes]
    points = []
    for combo in itertools.product(*blocks):
        merged: dict[str, Any] = {}
        for part in combo:
            merged.update(part)
        points.append({k: merged[k] for k in order})
    return points


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec TOML file (InputError with a one-line message).

    Args:
        path: the spec file; its ``base`` is relative to its folder.

    Returns:
        The validated ``SweepSpec``.

    Raises:
        InputError: the file cannot be read or the spec is not valid.
    """
    path = Path(path)
    return sweep_spec_from_dict(read_toml(path), str(path), path.parent)
