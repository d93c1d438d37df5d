"""Scenario files: TOML -> a frozen, validated ``Scenario`` (mm, N, MPa, rad).

All user-input checking of scenario files happens here, once. Every problem is
an ``InputError`` whose one-line message names the file, the field and what is
wrong, e.g. ``scenarios/x.toml: tissue.height_mm: must be > 0, got -3``. The
CLI prints it and exits with code 2. Unknown tables and fields are errors.

Layout (defaults in brackets; ``width_mm`` and ``height_mm`` are required)::

    name = "block_10x10"                 # [file stem]
    description = "..."                  # [""]

    [tissue]
    width_mm = 100.0                     # W: reference body [0, W] x [0, H]
    height_mm = 100.0                    # H
    thickness_mm = 20.0                  # [DEFAULT_THICKNESS_MM] out-of-plane depth
    lam_MPa = 0.189151                   # [paper] Lamé lambda
    mu_MPa = 0.147688                    # [paper] Lamé mu
    spacing_mm = 2.5                     # [2.5] particle spacing h away from the needle
    needle_spacing_mm = 0.625            # [0.625] spacing around the bite (h / 2^k)
    dilation_factor = 1.5                # [DEFAULT_DILATION_FACTOR] kernel a = c h
    material = "svk"                     # ["svk"] Saint Venant-Kirchhoff (the paper's) |
                                         # neo-hookean (same moduli, stable in compression)
    clamped_edge = "right"               # ["right"] left | right | bottom
    supported_edge = "none"              # ["none"] | bottom: a frictionless elastic
                                         # support (the table) under that edge; the
                                         # paper has none, so thin blocks sag
    support_stiffness_MPa_per_mm = 1.0   # [1.0] its spring stiffness

    [needle]
    radius_mm = 8.88                     # [Ethicon SH]
    step_rad = 0.08                      # [paper] rotation per insertion step
    friction_N_per_mm = 0.0602           # [paper] per mm of inserted length, whole object
    cutting_force_N = 0.7                # [paper] at the tip, whole object
    cutting_radius_mm = 1.5              # [1.5] the cutting force is spread over the
                                         # material within this radius of the tip
                                         # (0: a point load, spread by the shape functions)
    breakthrough_mm = 0.25               # [0.25] the tip tears through to the surface when
                                         # less material than this is left above it

    [bite]
    centre_x_mm = 25.0                   # [25] needle centre on the top edge
    direction = "clockwise"              # ["clockwise"]: enter at centre + R, exit at
                                         # centre - R; "counterclockwise": the mirror

    [solver]
    max_newton_iterations = 30           # [30] per attempt
    constraint_tol_mm = 1e-9             # [1e-9] track points on the arc

    [robot]                              # see stitchsim.robot.config
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stitchsim.errors import InputError
from stitchsim.needles import DEFAULT_NEEDLE, NEEDLE_PRESETS
from stitchsim.rkpm.material import MATERIALS
from stitchsim.rkpm.model import DEFAULT_DILATION_FACTOR

#: Paper values (Heydari Khabbaz & Patriciu 2011).
PAPER_LAM_MPA = 0.189151
PAPER_MU_MPA = 0.147688
SH_RADIUS_MM = NEEDLE_PRESETS["SH"].radius_mm
PAPER_STEP_RAD = 0.08
PAPER_FRICTION_N_PER_MM = 0.0602
PAPER_CUTTING_FORCE_N = 0.7

#: Out-of-plane thickness that turns the paper's per-object forces into the 2D
#: model's forces per mm. Calibrated once on the 10x10 object against Table 1's
#: unplanned error (1.89 mm) by ``stitchsim calibrate`` (see README); the other
#: objects are predictions. The scenario files carry the calibrated value.
DEFAULT_THICKNESS_MM = 20.0


@dataclass(frozen=True)
class TissueSpec:
    width_mm: float
    height_mm: float
    thickness_mm: float = DEFAULT_THICKNESS_MM
    lam_MPa: float = PAPER_LAM_MPA
    mu_MPa: float = PAPER_MU_MPA
    spacing_mm: float = 2.5
    needle_spacing_mm: float = 0.625
    dilation_factor: float = DEFAULT_DILATION_FACTOR
    material: str = "svk"
    clamped_edge: str = "right"
    supported_edge: str = "none"
    support_stiffness_MPa_per_mm: float = 1.0


@dataclass(frozen=True)
class NeedleSpec:
    #: a name from ``stitchsim.needles.NEEDLE_PRESETS``; it sets radius_mm, arc_rad and
    #: wire_diameter_mm unless the file gives them
    preset: str = DEFAULT_NEEDLE
    radius_mm: float = SH_RADIUS_MM
    arc_rad: float = math.pi
    wire_diameter_mm: float = NEEDLE_PRESETS[DEFAULT_NEEDLE].wire_diameter_mm
    step_rad: float = PAPER_STEP_RAD
    friction_N_per_mm: float = PAPER_FRICTION_N_PER_MM
    cutting_force_N: float = PAPER_CUTTING_FORCE_N
    cutting_radius_mm: float = 1.5
    breakthrough_mm: float = 0.25


@dataclass(frozen=True)
class BiteSpec:
    centre_x_mm: float = 25.0
    direction: str = "clockwise"

    @property
    def turn_sign(self) -> int:
        """+1 counter-clockwise, -1 clockwise (the sign of d theta per step)."""
        return -1 if self.direction == "clockwise" else 1


@dataclass(frozen=True)
class SolverSpec:
    max_newton_iterations: int = 30
    constraint_tol_mm: float = 1e-9


@dataclass(frozen=True)
class Scenario:
    name: str
    tissue: TissueSpec
    needle: NeedleSpec = field(default_factory=NeedleSpec)
    bite: BiteSpec = field(default_factory=BiteSpec)
    solver: SolverSpec = field(default_factory=SolverSpec)
    robot: Any = None  # stitchsim.robot.config.RobotConfig, or None for the default
    description: str = ""
    source: str = "<memory>"

    # -------------------------------------------------------------- geometry
    @property
    def entry_point_mm(self) -> tuple[float, float]:
        """Reference entry point on the top edge (the tip starts here)."""
        c, r = self.bite.centre_x_mm, self.needle.radius_mm
        return (c - self.bite.turn_sign * r, self.tissue.height_mm)

    @property
    def desired_exit_mm(self) -> tuple[float, float]:
        """Reference exit point the surgeon wants: 2R from the entry on the same circle."""
        c, r = self.bite.centre_x_mm, self.needle.radius_mm
        return (c + self.bite.turn_sign * r, self.tissue.height_mm)

    def replace(self, **sections: Any) -> Scenario:
        """A copy with whole sections replaced (validated like a file)."""
        new = dataclasses.replace(self, **sections)
        validate(new, new.source)
        return new

    def with_values(self, **dotted: float | str) -> Scenario:
        """A copy with fields changed by dotted name: with_values(**{"tissue.lam_MPa": 0.2})."""
        sections: dict[str, Any] = {}
        for key, value in dotted.items():
            section, _, name = key.partition(".")
            current = sections.get(section, getattr(self, section))
            sections[section] = dataclasses.replace(current, **{name: value})
        return self.replace(**sections)

    def to_dict(self) -> dict[str, Any]:
        out = {"name": self.name, "description": self.description}
        for section in ("tissue", "needle", "bite", "solver"):
            out[section] = dataclasses.asdict(getattr(self, section))
        if self.robot is not None and hasattr(self.robot, "to_dict"):
            out["robot"] = self.robot.to_dict()
        return out


_SECTIONS: dict[str, type] = {"tissue": TissueSpec, "needle": NeedleSpec, "bite": BiteSpec,
                              "solver": SolverSpec}
_REQUIRED = {("tissue", "width_mm"), ("tissue", "height_mm")}
_CHOICES = {("tissue", "clamped_edge"): ("left", "right", "bottom"),
            ("tissue", "material"): tuple(MATERIALS),
            ("tissue", "supported_edge"): ("none", "left", "right", "bottom"),
            ("bite", "direction"): ("clockwise", "counterclockwise")}


def _fail(source: str, name: str, what: str) -> InputError:
    return InputError(f"{source}: {name}: {what}")


def _coerce(source: str, name: str, value: Any, default: Any) -> Any:
    """Type-check one value against the type of its default."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise _fail(source, name, f"must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, name, f"must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(source, name, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise _fail(source, name, f"must be finite, got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise _fail(source, name, f"must be a string, got {value!r}")
        return value
    return value


def scenario_from_dict(data: dict[str, Any], source: str = "<memory>",
                       default_name: str = "scenario") -> Scenario:
    """Build and validate a Scenario from parsed TOML (a nested dict)."""
    if not isinstance(data, dict):
        raise _fail(source, "<top>", "must be a TOML table")
    known_top = {"name", "description", "robot", *_SECTIONS}
    for key in data:
        if key not in known_top:
            raise _fail(source, key,
                        f"unknown field (expected one of: {', '.join(sorted(known_top))})")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        raise _fail(source, "name", f"must be a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail(source, "description", f"must be a string, got {description!r}")
    sections: dict[str, Any] = {}
    for section, cls in _SECTIONS.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise _fail(source, section, "must be a table ([" + section + "])")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for key in table:
            if key not in fields:
                raise _fail(source, f"{section}.{key}",
                            f"unknown field (expected one of: {', '.join(fields)})")
        values = {}
        for fname, f in fields.items():
            dotted = f"{section}.{fname}"
            if fname in table:
                default = f.default if f.default is not dataclasses.MISSING else 0.0
                values[fname] = _coerce(source, dotted, table[fname], default)
            elif (section, fname) in _REQUIRED:
                raise _fail(source, dotted, "missing (required)")
        sections[section] = cls(**values)
    robot = None
    if "robot" in data:
        robot = _robot_from_dict(data["robot"], source)
    scenario = Scenario(name=name, description=description, robot=robot, source=source,
                        **sections)
    validate(scenario, source)
    return scenario


def _robot_from_dict(table: Any, source: str):
    if not isinstance(table, dict):
        raise _fail(source, "robot", "must be a table ([robot])")
    try:
        from stitchsim.robot.config import robot_config_from_dict
    except ImportError:  # pragma: no cover - robot package not installed
        raise _fail(source, "robot", "the robot package is not available") from None
    return robot_config_from_dict(table, source)


def validate(s: Scenario, source: str) -> None:
    """Range and physical-consistency checks (raise InputError naming the field)."""
    t, n, b, so = s.tissue, s.needle, s.bite, s.solver

    def positive(name: str, value: float) -> None:
        if not value > 0:
            raise _fail(source, name, f"must be > 0, got {value!r}")

    def non_negative(name: str, value: float) -> None:
        if not value >= 0:
            raise _fail(source, name, f"must be >= 0, got {value!r}")

    for name in ("width_mm", "height_mm", "thickness_mm", "lam_MPa", "mu_MPa", "spacing_mm"):
        positive(f"tissue.{name}", getattr(t, name))
    if not 1.0 < t.dilation_factor <= 4.0:
        raise _fail(source, "tissue.dilation_factor", f"must be in (1, 4], got {t.dilation_factor}")
    for (section, fname), choices in _CHOICES.items():
        value = getattr(getattr(s, section), fname)
        if value not in choices:
            raise _fail(source, f"{section}.{fname}",
                        f"must be one of {', '.join(choices)}, got {value!r}")
    positive("tissue.support_stiffness_MPa_per_mm", t.support_stiffness_MPa_per_mm)
    if t.supported_edge == t.clamped_edge:
        raise _fail(source, "tissue.supported_edge",
                    f"the {t.clamped_edge} edge is already clamped")
    positive("needle.radius_mm", n.radius_mm)
    if not 0 < n.step_rad <= 0.5:
        raise _fail(source, "needle.step_rad", f"must be in (0, 0.5] rad, got {n.step_rad}")
    non_negative("needle.friction_N_per_mm", n.friction_N_per_mm)
    non_negative("needle.cutting_force_N", n.cutting_force_N)
    non_negative("needle.cutting_radius_mm", n.cutting_radius_mm)
    non_negative("needle.breakthrough_mm", n.breakthrough_mm)
    if n.breakthrough_mm > n.radius_mm / 4:
        raise _fail(source, "needle.breakthrough_mm",
                    f"must be at most a quarter of the needle radius, got {n.breakthrough_mm}")
    if n.cutting_radius_mm > n.radius_mm / 2:
        raise _fail(source, "needle.cutting_radius_mm",
                    f"must be at most half the needle radius, got {n.cutting_radius_mm}")
    if n.radius_mm >= t.height_mm:
        raise _fail(source, "needle.radius_mm",
                    f"the needle ({n.radius_mm} mm) would pass through the bottom of a "
                    f"{t.height_mm} mm high block: the radius must be below tissue.height_mm")
    if 2 * n.radius_mm >= t.width_mm:
        raise _fail(source, "needle.radius_mm",
                    f"a bite of 2R = {2 * n.radius_mm} mm does not fit the "
                    f"{t.width_mm} mm wide block")
    positive("tissue.needle_spacing_mm", t.needle_spacing_mm)
    ratio = t.spacing_mm / t.needle_spacing_mm
    levels = round(math.log2(ratio)) if ratio >= 1 else -1
    if levels < 0 or abs(ratio - 2**levels) > 1e-9 * ratio:
        raise _fail(source, "tissue.needle_spacing_mm",
                    f"must be tissue.spacing_mm divided by a power of 2 (1, 2, 4, ...), got "
                    f"{t.needle_spacing_mm} with spacing_mm = {t.spacing_mm}")
    segment = n.radius_mm * n.step_rad
    if t.needle_spacing_mm > 1.5 * segment:
        raise _fail(source, "tissue.needle_spacing_mm",
                    f"must be at most 1.5 x the track segment R * step_rad = {segment:.3g} mm, "
                    f"or the pointwise track constraints lock the tissue; got "
                    f"{t.needle_spacing_mm}")
    if t.spacing_mm > min(t.width_mm, t.height_mm) / 4:
        raise _fail(source, "tissue.spacing_mm", "must give at least 4 particle spacings "
                    "across the block")
    lo, hi = b.centre_x_mm - n.radius_mm, b.centre_x_mm + n.radius_mm
    if lo <= 0 or hi >= t.width_mm:
        raise _fail(source, "bite.centre_x_mm",
                    f"the bite [{lo:g}, {hi:g}] mm leaves the top edge [0, {t.width_mm:g}] mm")
    if so.max_newton_iterations < 1:
        raise _fail(source, "solver.max_newton_iterations", "must be >= 1")
    positive("solver.constraint_tol_mm", so.constraint_tol_mm)


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML file ``path``; InputError naming the file if it cannot be read."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{source}: file not found") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError, OSError) as exc:
        raise InputError(f"{source}: cannot read ({exc.__class__.__name__})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: TOML syntax error: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (InputError with a one-line message)."""
    path = Path(path)
    return scenario_from_dict(read_toml(path), str(path), default_name=path.stem)
