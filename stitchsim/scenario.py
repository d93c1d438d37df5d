"""Scenario files: TOML -> a frozen, validated ``Scenario`` (mm, N, MPa, rad).

All user-input checking of scenario files happens here, once. Every problem is
an ``InputError`` whose one-line message names the file, the field and what is
wrong, e.g. ``scenarios/x.toml: tissue.height_mm: must be > 0, got -3.0``. The
CLI prints it and exits with code 2. Unknown tables and fields are errors. The sections
are read by ``stitchsim.config`` (the field checks are declared on the dataclasses);
``validate`` adds the checks between fields, the particle-count limit (``MAX_PARTICLES``,
estimated without building the model) and the robot's arm file.

Layout (defaults in brackets; ``width_mm`` and ``height_mm`` are required)::

    name = "block_10x10"                 # [file stem]
    description = "..."                  # [""]

    [tissue]
    width_mm = 100.0                     # W: reference body [0, W] x [0, H]
    height_mm = 100.0                    # H
    thickness_mm = 4.5512                # [DEFAULT_THICKNESS_MM, calibrated] depth
    lam_MPa = 0.189151                   # [paper] Lamé lambda
    mu_MPa = 0.147688                    # [paper] Lamé mu
    spacing_mm = 2.5                     # [2.5] particle spacing h away from the needle
    needle_spacing_mm = 0.625            # [0.625] spacing around the bite (h / 2^k)
    track_spacing_mm = 0.625             # [0.625] spacing along the needle's path, but
                                         # within 3 mm of the entry (needle_spacing_mm /
                                         # 2^k; at or above it: no finer zone)
    dilation_factor = 1.5                # [DEFAULT_DILATION_FACTOR] kernel a = c h
    material = "neo-hookean"             # ["neo-hookean"] elliptic at every stretch |
                                         # "svk": Saint Venant-Kirchhoff (softens and
                                         # loses ellipticity in compression); the paper
                                         # gives only the two Lamé parameters
    clamped_edge = "right"               # ["right"] left | right | bottom
    supported_edge = "none"              # ["none"] | bottom: a frictionless elastic
                                         # support (the table) under that edge; the
                                         # paper has none, so thin blocks sag
    support_stiffness_MPa_per_mm = 1.0   # [1.0] its spring stiffness

    [needle]
    preset = "SH"                        # ["SH"] | "CT-1" (stitchsim.needles): sets
                                         # radius_mm, arc_rad and wire_diameter_mm
                                         # unless they are given here
    radius_mm = 8.88                     # [Ethicon SH]
    arc_rad = 3.14159                    # [pi] in [pi, 2 pi): at least a half circle
    wire_diameter_mm = 0.66              # [SH] > 0, below radius_mm / 4
    step_rad = 0.08                      # [paper] rotation per insertion step
    friction_N_per_mm = 0.0602           # [paper] per mm of inserted length, whole object
    cutting_force_N = 0.7                # [paper] at the tip, whole object
    cutting_radius_mm = 1.5              # [1.5] the cutting force is spread over the
                                         # material within this radius of the tip
                                         # (0: a point load, spread by the shape functions)
    breakthrough_mm = 0.25               # [0.25] the tip tears through to the surface when
                                         # less material than this is left above it
    track_hold = "wire"                  # ["wire"]: each track point holds the mean
                                         # displacement over the wire's radius (needs
                                         # linear_solver "krylov") | "point": the paper's
                                         # material points
    entry_hold_radius_mm = 0.0           # [0: as the track] the needle holds the entry's
                                         # mean displacement over this radius (needs
                                         # linear_solver "krylov")

    [bite]
    centre_x_mm = 25.0                   # [25] needle centre on the top edge
    direction = "clockwise"              # ["clockwise"]: enter at centre + R, exit at
                                         # centre - R; "counterclockwise": the mirror

    [solver]
    max_newton_iterations = 30           # [30] per attempt
    constraint_tol_mm = 1e-9             # [1e-9] track points on the arc
    linear_solver = "krylov"             # ["krylov"]: GMRES on the exact tangent with a
                                         # reused factorisation as preconditioner;
                                         # "direct": factor at every Newton iteration
    backend = "auto"                     # ["auto"]: PARDISO where pypardiso loads, else
                                         # SuperLU; or "pardiso", "superlu"
    single_precision_preconditioner = true  # [true] krylov: the preconditioner's factors
                                         # in single precision (PARDISO)
    exact_krylov_steps = false           # [false] krylov: every Newton step solved to
                                         # round-off (slower; where line searches stall)

    [grasp]                              # [none] counter-traction: forceps hold the
                                         # top surface next to the bite
    position_mm = 12.0                   # x of the jaws' centre on the top edge (required)
    width_mm = 3.0                       # [3.0] the jaws' width along the surface
    pull_mm = [0.0, 0.0]                 # [hold] the jaws' displacement (x, y) reached at
                                         # the end of the stitch, ramped in with the
                                         # needle's turn (zero: hold in place)
    force_limit_N = 5.0                  # [5.0] most grasp force the plan may use
    [robot]                              # see stitchsim.robot.config
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stitchsim.config import (
    check_dataclass,
    check_keys,
    check_table,
    check_text,
    read_dataclass,
    setting,
)
from stitchsim.errors import InputError
from stitchsim.needles import DEFAULT_NEEDLE, NEEDLE_PRESETS
from stitchsim.rkpm.material import DEFAULT_MATERIAL, MATERIALS
from stitchsim.rkpm.particles import DEFAULT_DILATION_FACTOR, graded_particle_count

#: Paper values (Heydari Khabbaz & Patriciu 2011).
PAPER_LAM_MPA = 0.189151
PAPER_MU_MPA = 0.147688
SH_RADIUS_MM = NEEDLE_PRESETS["SH"].radius_mm
PAPER_STEP_RAD = 0.08
PAPER_FRICTION_N_PER_MM = 0.0602
PAPER_CUTTING_FORCE_N = 0.7

#: Out-of-plane thickness (mm) that turns the paper's per-object forces into the 2D
#: model's forces per mm. Calibrated once on the 10x10 object against Table 1's
#: unplanned error (1.89 mm) by ``stitchsim calibrate`` (see README); the other
#: objects are predictions. The paper scenario files carry the same calibrated value, so a
#: scenario that leaves thickness_mm out gets the calibrated forces.
DEFAULT_THICKNESS_MM = 4.5512

#: Largest particle count a scenario may ask for, estimated from the block, the spacings and
#: the refinement zones around the bite before anything is built: one run's assembly and
#: factorisation then fits a 24 GiB machine (parallel workers each need their own; the
#: peak memory is in docs/performance.md).
MAX_PARTICLES = 60_000

#: Most refinement levels between tissue.spacing_mm and tissue.needle_spacing_mm.
MAX_REFINEMENT_LEVELS = 30

#: Bounds of a scenario's numbers: every one has a lower and an upper bound, far outside
#: any tissue, needle or solver setting that makes sense and inside what arithmetic on them
#: keeps finite (a test holds every numeric field to having both).
#: Shortest length (mm): a micrometre.
MIN_LENGTH_MM = 1e-3
#: Longest block side, spacing or depth (mm): a metre.
MAX_BLOCK_MM = 1000.0
#: Largest needle radius (mm).
MAX_NEEDLE_RADIUS_MM = 100.0
#: Moduli and support stiffness (MPa, MPa/mm): from far below soft tissue's (0.1 MPa) to
#: above steel's (2e5 MPa).
MIN_MODULUS_MPA = 1e-6
MAX_MODULUS_MPA = 1e6
#: Largest force, force per length or force limit (N, N/mm).
MAX_FORCE_N = 1e4
#: Most Newton iterations per solve.
MAX_NEWTON_ITERATIONS = 10_000
#: Narrowest jaws (mm).
MIN_JAW_WIDTH_MM = 0.1

#: Needle fields that ``needle.preset`` sets unless they are given explicitly.
PRESET_FIELDS = ("radius_mm", "arc_rad", "wire_diameter_mm")
#: ``needle.track_hold``: a track point holds its material point, or its mean over the wire
TRACK_HOLDS = ("point", "wire")


@dataclass(frozen=True)
class TissueSpec:
    """The ``[tissue]`` table: the block, its material and its particle resolution.

    Attributes:
        width_mm: W, the reference body is [0, W] x [0, H], mm (required).
        height_mm: H, mm (required).
        thickness_mm: the out-of-plane thickness, mm: the paper's per-object forces are
            divided by it (``DEFAULT_THICKNESS_MM``, calibrated).
        lam_MPa: Lame lambda, MPa.
        mu_MPa: Lame mu, MPa.
        spacing_mm: the particle spacing h away from the needle, mm.
        needle_spacing_mm: the spacing around the bite, h / 2^k, mm.
        dilation_factor: c of the kernel support a = c h, dimensionless.
        material: a ``MATERIALS`` name ("svk", "neo-hookean").
        clamped_edge: "left", "right" or "bottom".
        supported_edge: "none", or the edge on a frictionless elastic support.
        support_stiffness_MPa_per_mm: the support's spring stiffness, MPa/mm.
    """

    #: no upper bound of their own: MAX_PARTICLES bounds them (with spacing_mm's bound)
    width_mm: float = setting(ge=MIN_LENGTH_MM)
    height_mm: float = setting(ge=MIN_LENGTH_MM)
    thickness_mm: float = setting(DEFAULT_THICKNESS_MM, ge=MIN_LENGTH_MM, le=MAX_BLOCK_MM)
    lam_MPa: float = setting(PAPER_LAM_MPA, ge=MIN_MODULUS_MPA, le=MAX_MODULUS_MPA)
    mu_MPa: float = setting(PAPER_MU_MPA, ge=MIN_MODULUS_MPA, le=MAX_MODULUS_MPA)
    spacing_mm: float = setting(2.5, ge=MIN_LENGTH_MM, le=MAX_BLOCK_MM)
    needle_spacing_mm: float = setting(0.625, ge=MIN_LENGTH_MM, le=MAX_BLOCK_MM)
    #: spacing along the needle's path but for the entry's neighbourhood (``track_zones``);
    #: at or above needle_spacing_mm: no finer zone
    track_spacing_mm: float = setting(0.625, ge=MIN_LENGTH_MM, le=MAX_BLOCK_MM)
    dilation_factor: float = setting(DEFAULT_DILATION_FACTOR, gt=1.0, le=4.0)
    material: str = setting(DEFAULT_MATERIAL, choices=MATERIALS)
    clamped_edge: str = setting("right", choices=("left", "right", "bottom"))
    supported_edge: str = setting("none", choices=("none", "left", "right", "bottom"))
    support_stiffness_MPa_per_mm: float = setting(1.0, ge=MIN_MODULUS_MPA,
                                                  le=MAX_MODULUS_MPA)


@dataclass(frozen=True)
class NeedleSpec:
    """The ``[needle]`` table: geometry, insertion step and the paper's forces.

    Attributes:
        radius_mm: the needle radius R, mm.
        wire_diameter_mm: the wire's diameter, mm (below R / 4).
        step_rad: the rotation per insertion step, rad.
        friction_N_per_mm: friction per mm of inserted length, whole object, N/mm.
        cutting_force_N: the cutting force at the tip, whole object, N.
        cutting_radius_mm: the cutting force is spread over the material within this
            radius of the tip, mm (0: a point load, spread by the shape functions).
        breakthrough_mm: the tip tears through to the surface when less material than
            this is left above it, mm.
        track_hold: how a track constraint holds the material: "point", its material
            point (the paper's); "wire", the displacement averaged over a bump of the
            wire's radius (``wire_diameter_mm`` / 2) around it, cut to the body. A point
            constraint's reaction is a point load: in 2D the strain beside it has no limit
            under refinement, and the finest needle zones fold there.
        entry_hold_radius_mm: the entry's track constraint holds the displacement averaged
            over a bump of this radius around the entry (cut to the body), mm; 0 holds it
            as ``track_hold`` holds every track point.
    """

    #: a name from ``stitchsim.needles.NEEDLE_PRESETS``; it sets radius_mm, arc_rad and
    #: wire_diameter_mm unless the file gives them
    preset: str = setting(DEFAULT_NEEDLE, choices=NEEDLE_PRESETS)
    radius_mm: float = setting(SH_RADIUS_MM, ge=MIN_LENGTH_MM, le=MAX_NEEDLE_RADIUS_MM)
    #: the needle's arc: at least a half circle, or it cannot reach from entry to exit
    arc_rad: float = setting(math.pi, ge=math.pi, lt=2 * math.pi, range_text="[pi, 2 pi)")
    wire_diameter_mm: float = setting(NEEDLE_PRESETS[DEFAULT_NEEDLE].wire_diameter_mm,
                                      ge=MIN_LENGTH_MM, le=MAX_NEEDLE_RADIUS_MM / 4)
    step_rad: float = setting(PAPER_STEP_RAD, gt=0, le=0.5)
    friction_N_per_mm: float = setting(PAPER_FRICTION_N_PER_MM, ge=0, le=MAX_FORCE_N)
    cutting_force_N: float = setting(PAPER_CUTTING_FORCE_N, ge=0, le=MAX_FORCE_N)
    cutting_radius_mm: float = setting(1.5, ge=0, le=MAX_NEEDLE_RADIUS_MM)
    breakthrough_mm: float = setting(0.25, ge=0, le=MAX_BLOCK_MM)
    track_hold: str = setting("wire", choices=TRACK_HOLDS)
    entry_hold_radius_mm: float = setting(0.0, ge=0, le=MAX_NEEDLE_RADIUS_MM)

    @property
    def track_hold_radius_mm(self) -> float:
        """The radius each track point after the entry is held over, mm (0: its
        material point)."""
        return self.wire_diameter_mm / 2 if self.track_hold == "wire" else 0.0

    @property
    def entry_radius_mm(self) -> float:
        """The radius the entry is held over, mm (0: its material point)."""
        return self.entry_hold_radius_mm or self.track_hold_radius_mm


@dataclass(frozen=True)
class BiteSpec:
    """The ``[bite]`` table.

    Attributes:
        centre_x_mm: the needle centre's x on the top edge, mm.
        direction: "clockwise" (enter at centre + R, exit at centre - R) or
            "counterclockwise" (the mirror).
    """

    centre_x_mm: float = setting(25.0)
    direction: str = setting("clockwise", choices=("clockwise", "counterclockwise"))

    @property
    def turn_sign(self) -> int:
        """+1 counter-clockwise, -1 clockwise (the sign of d theta per step)."""
        return -1 if self.direction == "clockwise" else 1


@dataclass(frozen=True)
class SolverSpec:
    """The ``[solver]`` table (``rkpm.solver.NewtonSettings``).

    Attributes:
        max_newton_iterations: Newton iterations per attempt.
        constraint_tol_mm: the tolerance on the track points' distance from the arc, mm.
        linear_solver: "krylov" (GMRES on the exact tangent, a reused factorisation as
            preconditioner) or "direct" (a factorisation every Newton iteration).
        backend: "auto" (PARDISO where pypardiso loads, else SuperLU), "pardiso" or
            "superlu".
        single_precision_preconditioner: krylov: the preconditioner's factors in single
            precision (PARDISO).
        exact_krylov_steps: krylov: every Newton step solved to round-off instead of the
            Eisenstat-Walker tolerance (``NewtonSettings.exact_krylov_steps``).
    """

    max_newton_iterations: int = setting(30, ge=1, le=MAX_NEWTON_ITERATIONS)
    constraint_tol_mm: float = setting(1e-9, ge=1e-15, le=0.1)
    linear_solver: str = setting("krylov", choices=("krylov", "direct"))
    backend: str = setting("auto", choices=("auto", "pardiso", "superlu"))
    single_precision_preconditioner: bool = setting(True)
    exact_krylov_steps: bool = setting(False)


#: The grasp force a forceps holds without slipping (N): at a 5 N pull, profiled jaws held
#: pig bowel without slip at 3 N pinch and without damage up to 15 N (Heijnsdijk, de
#: Visser, Dankelman, Gouma, "Slip and damage properties of jaws of laparoscopic
#: graspers", Surg Endosc 18:974-979, 2004).
DEFAULT_GRASP_FORCE_LIMIT_N = 5.0
#: Default jaw width along the surface (mm): a 5 mm laparoscopic or DeBakey forceps' tip.
DEFAULT_JAW_WIDTH_MM = 3.0
#: The jaws keep at least this much material (mm) between them and the bite's entry and
#: exit points (the needle's tip and swage pass there).
GRASP_BITE_CLEARANCE_MM = 0.5
#: Largest accepted |component| of grasp.pull_mm (mm).
GRASP_PULL_LIMIT_MM = 20.0


@dataclass(frozen=True)
class GraspSpec:
    """Counter-traction: forceps hold the top surface around ``position_mm`` over
    ``width_mm`` and move it by ``pull_mm`` (ramped in with the needle's turn).

    Attributes:
        position_mm: x of the jaws' centre on the top edge, mm (required).
        width_mm: the jaws' width along the surface, mm.
        pull_mm: the jaws' displacement (x, y) reached at the end of the stitch, mm
            (zero: hold in place).
        force_limit_N: the most grasp force the plan may use (whole object), N.
    """

    position_mm: float = setting()
    width_mm: float = setting(DEFAULT_JAW_WIDTH_MM, ge=MIN_JAW_WIDTH_MM, le=MAX_BLOCK_MM)
    pull_mm: tuple[float, float] = setting((0.0, 0.0), ge=-GRASP_PULL_LIMIT_MM,
                                           le=GRASP_PULL_LIMIT_MM,
                                           what="2 numbers [x, y] in mm")
    force_limit_N: float = setting(DEFAULT_GRASP_FORCE_LIMIT_N, gt=0, le=MAX_FORCE_N)

    @property
    def holds_in_place(self) -> bool:
        """True if ``pull_mm`` is zero."""
        return not any(self.pull_mm)


def preset_values(name: str) -> dict[str, float]:
    """The needle fields a preset sets (``PRESET_FIELDS``): radius, arc, wire diameter.

    Args:
        name: a ``NEEDLE_PRESETS`` name.

    Returns:
        {"radius_mm": mm, "arc_rad": rad, "wire_diameter_mm": mm}.
    """
    preset = NEEDLE_PRESETS[name]
    return {f: getattr(preset, f) for f in PRESET_FIELDS}


@dataclass(frozen=True)
class Scenario:
    """One stitch: the validated sections of a scenario file (module docstring).

    Build one with ``load_scenario`` or ``scenario_from_dict``; change one with
    ``with_values`` or ``replace`` (both validate).

    Attributes:
        name: the scenario's name (the file stem by default).
        tissue: the ``[tissue]`` table.
        needle: the ``[needle]`` table.
        bite: the ``[bite]`` table.
        solver: the ``[solver]`` table.
        description: free text.
        source: the file it was read from ("<memory>" if built in code).
    """

    name: str
    tissue: TissueSpec
    needle: NeedleSpec = field(default_factory=NeedleSpec)
    bite: BiteSpec = field(default_factory=BiteSpec)
    solver: SolverSpec = field(default_factory=SolverSpec)
    robot: Any = None  # stitchsim.robot.config.RobotConfig, or None for the default
    grasp: GraspSpec | None = None  # counter-traction, or None: the needle alone
    description: str = ""
    source: str = "<memory>"

    # -------------------------------------------------------------- geometry
    @property
    def entry_point_mm(self) -> tuple[float, float]:
        """Reference entry point on the top edge (the tip starts here), (x, y) mm."""
        c, r = self.bite.centre_x_mm, self.needle.radius_mm
        return (c - self.bite.turn_sign * r, self.tissue.height_mm)

    @property
    def desired_exit_mm(self) -> tuple[float, float]:
        """Reference exit point the surgeon wants: 2R from the entry on the same circle,
        (x, y) mm."""
        c, r = self.bite.centre_x_mm, self.needle.radius_mm
        return (c + self.bite.turn_sign * r, self.tissue.height_mm)

    def replace(self, **sections: Any) -> Scenario:
        """A copy with whole sections replaced (validated like a file).

        Args:
            **sections: field name -> new value (``tissue=TissueSpec(...)``, ``grasp=``...).

        Returns:
            The new ``Scenario``.

        Raises:
            InputError: the copy is not a valid scenario (naming the field).
        """
        new = dataclasses.replace(self, **sections)
        validate(new, new.source)
        return new

    def with_values(self, **dotted: float | str) -> Scenario:
        """A copy with fields changed by dotted name: with_values(**{"tissue.lam_MPa": 0.2}).

        Setting ``needle.preset`` also sets the preset's radius, arc and wire diameter,
        unless the same call gives them.

        Args:
            **dotted: "section.field" -> value, in the field's unit (its name says it).

        Returns:
            The new, validated ``Scenario``.

        Raises:
            InputError: the copy is not a valid scenario (e.g. a grasp without
                ``grasp.position_mm``).
        """
        preset = dotted.get("needle.preset")
        if isinstance(preset, str) and preset in NEEDLE_PRESETS:
            dotted = {**{f"needle.{k}": v for k, v in preset_values(preset).items()},
                      **dotted}
        sections: dict[str, Any] = {}
        for key, value in dotted.items():
            section, _, name = key.partition(".")
            current = sections.get(section, getattr(self, section))
            if current is None and section == "grasp":
                current = GraspSpec(position_mm=math.nan)  # position_mm must come too
            sections[section] = dataclasses.replace(current, **{name: value})
        return self.replace(**sections)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as nested dicts, like the TOML file (without ``source``)."""
        out = {"name": self.name, "description": self.description}
        for section in ("tissue", "needle", "bite", "solver"):
            out[section] = dataclasses.asdict(getattr(self, section))
        if self.robot is not None and hasattr(self.robot, "to_dict"):
            out["robot"] = self.robot.to_dict()
        if self.grasp is not None:
            out["grasp"] = dataclasses.asdict(self.grasp)
            out["grasp"]["pull_mm"] = list(self.grasp.pull_mm)
        return out


_SECTIONS: dict[str, type] = {"tissue": TissueSpec, "needle": NeedleSpec, "bite": BiteSpec,
                              "solver": SolverSpec}
_TOP_FIELDS = ("name", "description", *_SECTIONS, "grasp", "robot")


#: The sections of a scenario that set the physics of an insertion (not its name,
#: description or robot): what ``physics_digest`` and ``physics_difference`` compare.
PHYSICS_SECTIONS = ("tissue", "needle", "bite", "solver", "grasp")


def _physics(s: Scenario) -> dict[str, Any]:
    data = s.to_dict()
    if track_levels(s.tissue) == 0:  # no track zone: its spacing changes nothing
        data["tissue"].pop("track_spacing_mm", None)
    if not s.needle.entry_hold_radius_mm:  # the paper's point hold: digests from before it
        data["needle"].pop("entry_hold_radius_mm", None)
    if s.needle.track_hold == "point":
        data["needle"].pop("track_hold", None)
    if not s.solver.exact_krylov_steps:  # the default steps: digests from before the option
        data["solver"].pop("exact_krylov_steps", None)
    return {k: data.get(k) for k in PHYSICS_SECTIONS}


def physics_digest(s: Scenario) -> str:
    """16 hex digits of SHA-256 of the scenario's physics (``PHYSICS_SECTIONS``, canonical
    JSON): equal for two scenarios that give the same insertion. The track spacing is left
    out where it refines nothing (``track_levels`` 0).

    Args:
        s: the scenario.

    Returns:
        16 lower-case hex digits.
    """
    import hashlib
    import json

    text = json.dumps(_physics(s), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def physics_difference(a: Scenario, b: Scenario) -> str | None:
    """The first field (dotted) whose value differs between the physics of ``a`` and
    ``b``, worded ``field: A, not B``; None if they give the same insertion.

    Args:
        a: one scenario.
        b: the other.

    Returns:
        The line, or None.
    """
    pa, pb = _physics(a), _physics(b)
    for section in PHYSICS_SECTIONS:
        va, vb = pa[section], pb[section]
        if va == vb:
            continue
        if not (isinstance(va, dict) and isinstance(vb, dict)):
            return f"{section}: {'present' if va else 'none'}, not {'present' if vb else 'none'}"
        for key in sorted(set(va) | set(vb)):
            if va.get(key) != vb.get(key):
                return f"{section}.{key}: {va.get(key)!r}, not {vb.get(key)!r}"
    return None


def scenario_from_dict(data: dict[str, Any], source: str = "<memory>",
                       default_name: str = "scenario") -> Scenario:
    """Build and validate a Scenario from parsed TOML (a nested dict).

    Args:
        data: the parsed file (``read_toml``).
        source: the file named in messages (and kept as ``Scenario.source``).
        default_name: the name where ``data`` has none.

    Returns:
        The validated ``Scenario``.

    Raises:
        InputError: an unknown table or field, a missing or wrong field, or an
            inconsistency between fields (``validate``).
    """
    check_table(data, source, "<top>")
    check_keys(data, _TOP_FIELDS, source)
    name = check_text(data.get("name", default_name), source, "name")
    description = check_text(data.get("description", ""), source, "description",
                             nonempty=False)
    sections: dict[str, Any] = {}
    for section, cls in _SECTIONS.items():
        table = check_table(data.get(section, {}), source, section)
        fill = None
        if section == "needle":
            preset = table.get("preset", DEFAULT_NEEDLE)
            if isinstance(preset, str) and preset in NEEDLE_PRESETS:
                fill = preset_values(preset)  # explicit values in the table win
        sections[section] = read_dataclass(cls, table, source, section, fill=fill)
    robot = None
    if "robot" in data:
        robot = _robot_from_dict(data["robot"], source)
    grasp = None
    if "grasp" in data:
        grasp = read_dataclass(GraspSpec, check_table(data["grasp"], source, "grasp"),
                               source, "grasp")
    scenario = Scenario(name=name, description=description, robot=robot, grasp=grasp,
                        source=source, **sections)
    validate(scenario, source)
    return scenario


def _robot_from_dict(table: Any, source: str):
    check_table(table, source, "robot")
    try:
        from stitchsim.robot.config import robot_config_from_dict
    except ImportError:  # pragma: no cover - robot package not installed
        raise InputError(source, "robot", "the robot package is not available") from None
    return robot_config_from_dict(table, source)


#: Refined particles reach this far (mm) beyond the needle circle's lower half.
NEEDLE_ZONE_MARGIN_MM = 2.5


def needle_zones(scenario: Scenario) -> list[tuple[float, float, float, float]]:
    """Nested refinement rectangles around the bite, coarse to fine (for ``graded_particles``).

    The finest covers the lower half-disc of the needle circle plus a margin, where the
    track can go; each coarser level extends two of its own spacings further. The track
    zones (``track_zones``) follow, finer still.

    Args:
        scenario: the scenario.

    Returns:
        One (x0, x1, y0, y1) rectangle per level, mm.
    """
    t, r = scenario.tissue, scenario.needle.radius_mm
    levels = int(round(math.log2(t.spacing_mm / t.needle_spacing_mm)))
    cx, H = scenario.bite.centre_x_mm, t.height_mm
    zones = []
    for level in range(1, levels + 1):
        grow = NEEDLE_ZONE_MARGIN_MM + sum(2 * t.spacing_mm / 2 ** (j - 1)
                                           for j in range(level + 1, levels + 1))
        zones.append((cx - r - grow, cx + r + grow, H - r - grow, H))
    return zones + track_zones(scenario)


#: The track zones stop this far (mm) short of the entry, on its side of the needle
#: zone: refined there, the rigid needle's end pressed sideways into the free surface
#: leaves SVK without an equilibrium at the first steps (docs/convergence.md).
TRACK_ZONE_ENTRY_CLEARANCE_MM = 3.0


def track_levels(tissue: TissueSpec) -> int:
    """Refinement levels of the track zones: log2(needle_spacing_mm / track_spacing_mm),
    0 where track_spacing_mm >= needle_spacing_mm.

    Args:
        tissue: the ``[tissue]`` table.

    Returns:
        The number of levels, >= 0.
    """
    ratio = tissue.needle_spacing_mm / tissue.track_spacing_mm
    return int(round(math.log2(ratio))) if ratio > 1 else 0


def track_zones(scenario: Scenario) -> list[tuple[float, float, float, float]]:
    """The refinement rectangles finer than the needle zone, coarse to fine (mm): level k,
    at needle_spacing_mm / 2^k, lies inside the finest needle zone (the needle circle's
    lower half plus ``NEEDLE_ZONE_MARGIN_MM``) two of its coarser neighbour's spacings in
    from each side it shares, and stops ``TRACK_ZONE_ENTRY_CLEARANCE_MM`` short of the
    entry (each finer level two spacings further), so the spacing halves at most once
    across any edge. Empty where ``track_levels`` is 0.

    Args:
        scenario: the scenario.

    Returns:
        One (x0, x1, y0, y1) rectangle per track level, mm (y1 the top edge).
    """
    t, r = scenario.tissue, scenario.needle.radius_mm
    cx, H = scenario.bite.centre_x_mm, t.height_mm
    entry_x = scenario.entry_point_mm[0]
    entry_side = 1.0 if entry_x > cx else -1.0
    outer = cx - entry_side * (r + NEEDLE_ZONE_MARGIN_MM)  # the exit's side
    inner = entry_x - entry_side * TRACK_ZONE_ENTRY_CLEARANCE_MM  # short of the entry
    y0 = H - r - NEEDLE_ZONE_MARGIN_MM
    zones = []
    for level in range(1, track_levels(t) + 1):
        coarser = t.needle_spacing_mm / 2 ** (level - 1)
        outer += entry_side * 2 * coarser
        y0 += 2 * coarser
        if level > 1:
            inner -= entry_side * 2 * coarser
        x0, x1 = sorted((outer, inner))
        zones.append((x0, x1, y0, H))
    return zones


def estimated_particle_count(s: Scenario) -> float:
    """Particles of the scenario's tissue (``stitchsim.insertion.build_tissue``), counted
    from the block, the spacings and the refinement zones without building anything
    (exact for valid scenarios; ``inf`` where the count overflows a float).

    Args:
        s: the scenario.

    Returns:
        The particle count, as a float.
    """
    t = s.tissue
    return graded_particle_count(t.width_mm, t.height_mm, t.spacing_mm, needle_zones(s))


def validate(s: Scenario, source: str) -> None:
    """Field checks (types' ranges and choices, declared on the dataclasses) and the
    physical-consistency checks between fields; InputError naming the field.

    Args:
        s: the scenario.
        source: the file named in messages.

    Raises:
        InputError: the first field that breaks a check (including the robot's and the
            grasp's, and the ``MAX_PARTICLES`` limit).
    """
    t, n, b = s.tissue, s.needle, s.bite
    for section in ("tissue", "needle", "bite", "solver"):
        check_dataclass(getattr(s, section), source, section)
    if s.robot is not None:
        from stitchsim.robot.config import check_ports, check_robot_config

        check_robot_config(s.robot, source)
        check_ports(s.robot, (t.width_mm, t.height_mm, t.thickness_mm), source)
    if s.grasp is not None:
        check_grasp(s, source)
    if t.supported_edge == t.clamped_edge:
        raise InputError(source, "tissue.supported_edge",
                         f"the {t.clamped_edge} edge is already clamped")
    if n.breakthrough_mm > n.radius_mm / 4:
        raise InputError(source, "needle.breakthrough_mm", "must be at most a quarter of the "
                         f"needle radius, got {n.breakthrough_mm}")
    if n.entry_hold_radius_mm > n.radius_mm / 4:
        raise InputError(source, "needle.entry_hold_radius_mm", "must be at most a quarter "
                         f"of the needle radius, got {n.entry_hold_radius_mm}")
    for name, held in (("entry_hold_radius_mm", n.entry_hold_radius_mm > 0),
                       ("track_hold", n.track_hold != "point")):
        if held and s.solver.linear_solver != "krylov":
            raise InputError(source, f"needle.{name}", "needs solver.linear_solver = "
                             "\"krylov\" (the direct path's tangent has the stiffness's "
                             "pattern, narrower than a held track point's)")
    if n.cutting_radius_mm > n.radius_mm / 2:
        raise InputError(source, "needle.cutting_radius_mm", "must be at most half the "
                         f"needle radius, got {n.cutting_radius_mm}")
    if not n.wire_diameter_mm < n.radius_mm / 4:
        raise InputError(source, "needle.wire_diameter_mm", "must be below a quarter of the "
                         f"needle radius ({n.radius_mm / 4:.4g} mm), got {n.wire_diameter_mm}")
    if n.radius_mm >= t.height_mm:
        raise InputError(source, "needle.radius_mm",
                         f"the needle ({n.radius_mm} mm) would pass through the bottom of a "
                         f"{t.height_mm} mm high block: the radius must be below "
                         "tissue.height_mm")
    if 2 * n.radius_mm >= t.width_mm:
        raise InputError(source, "needle.radius_mm",
                         f"a bite of 2R = {2 * n.radius_mm} mm does not fit the "
                         f"{t.width_mm} mm wide block")
    ratio = t.spacing_mm / t.needle_spacing_mm
    if not ratio <= 2.0**MAX_REFINEMENT_LEVELS:
        raise InputError(source, "tissue.needle_spacing_mm",
                         f"must be at least tissue.spacing_mm / 2^{MAX_REFINEMENT_LEVELS}, got "
                         f"{t.needle_spacing_mm} with spacing_mm = {t.spacing_mm}")
    levels = round(math.log2(ratio)) if ratio >= 1 else -1
    if levels < 0 or abs(ratio - 2**levels) > 1e-9 * ratio:
        raise InputError(source, "tissue.needle_spacing_mm",
                         "must be tissue.spacing_mm divided by a power of 2 (1, 2, 4, ...), "
                         f"got {t.needle_spacing_mm} with spacing_mm = {t.spacing_mm}")
    if t.track_spacing_mm < t.needle_spacing_mm:
        track_ratio = t.needle_spacing_mm / t.track_spacing_mm
        track = round(math.log2(track_ratio))
        if abs(track_ratio - 2**track) > 1e-9 * track_ratio:
            raise InputError(source, "tissue.track_spacing_mm",
                             "must be tissue.needle_spacing_mm divided by a power of 2 "
                             f"(1, 2, 4, ...), got {t.track_spacing_mm} with "
                             f"needle_spacing_mm = {t.needle_spacing_mm}")
        if levels + track > MAX_REFINEMENT_LEVELS:
            raise InputError(source, "tissue.track_spacing_mm",
                             f"must be at least tissue.spacing_mm / 2^{MAX_REFINEMENT_LEVELS}"
                             f", got {t.track_spacing_mm} with spacing_mm = {t.spacing_mm}")
        x0, x1, y0, _ = track_zones(s)[-1]
        if x1 - x0 < 4 * t.track_spacing_mm or t.height_mm - y0 < 4 * t.track_spacing_mm:
            raise InputError(source, "tissue.track_spacing_mm",
                             f"leaves its finest zone narrower than 4 spacings "
                             f"({t.track_spacing_mm} mm) around the needle of radius "
                             f"{n.radius_mm} mm")
    # the particles along the needle's path: the track zones' where there are any (the
    # entry's 3 mm keep the needle zone's spacing, which holds there: docs/convergence.md)
    segment = n.radius_mm * n.step_rad
    field, path_spacing = (("tissue.track_spacing_mm", t.track_spacing_mm)
                           if t.track_spacing_mm < t.needle_spacing_mm
                           else ("tissue.needle_spacing_mm", t.needle_spacing_mm))
    if path_spacing > 1.5 * segment:
        raise InputError(source, field,
                         f"must be at most 1.5 x the track segment R * step_rad = "
                         f"{segment:.3g} mm, or the pointwise track constraints lock the "
                         f"tissue; got {path_spacing}")
    if t.spacing_mm > min(t.width_mm, t.height_mm) / 4:
        raise InputError(source, "tissue.spacing_mm", "must give at least 4 particle spacings "
                         "across the block")
    lo, hi = b.centre_x_mm - n.radius_mm, b.centre_x_mm + n.radius_mm
    if lo <= 0 or hi >= t.width_mm:
        raise InputError(source, "bite.centre_x_mm",
                         f"the bite [{lo:g}, {hi:g}] mm leaves the top edge "
                         f"[0, {t.width_mm:g}] mm")
    count = estimated_particle_count(s)
    if not count <= MAX_PARTICLES:
        coarse = graded_particle_count(t.width_mm, t.height_mm, t.spacing_mm, [])
        raise InputError(source, "tissue", f"needs {count:.3g} particles ({coarse:.3g} at "
                         f"spacing_mm = {t.spacing_mm:g} over width_mm x height_mm = "
                         f"{t.width_mm:g} x {t.height_mm:g}, the rest refined to "
                         f"needle_spacing_mm = {t.needle_spacing_mm:g} around the bite), "
                         f"more than the limit of {MAX_PARTICLES:,}")


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML file ``path``; InputError naming the file if it cannot be read.

    Args:
        path: the TOML file.

    Returns:
        The parsed tables (nested dicts).

    Raises:
        InputError: the file is missing, unreadable or not valid TOML.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(source, None, "file not found") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError, OSError) as exc:
        raise InputError(source, None, f"cannot read ({exc.__class__.__name__})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, None, f"TOML syntax error: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Args:
        path: the scenario file (TOML; lengths mm, forces N, moduli MPa, angles rad).

    Returns:
        The frozen, validated ``Scenario``.

    Raises:
        InputError: a missing or unreadable file, or a wrong field (one line naming the
            file, the field and the problem).
    """
    path = Path(path)
    return scenario_from_dict(read_toml(path), str(path), default_name=path.stem)


def check_grasp(s: Scenario, source: str) -> None:
    """The grasp's jaws on the top edge, outside the bite (with ``GRASP_BITE_CLEARANCE_MM``
    to its entry and exit), the field checks of ``GraspSpec``.

    Args:
        s: a scenario with a ``grasp``.
        source: the file named in messages.

    Raises:
        InputError: a field out of range, no ``position_mm``, jaws off the top edge or
            overlapping the bite.
    """
    g, W = s.grasp, s.tissue.width_mm
    check_dataclass(g, source, "grasp")
    if not math.isfinite(g.position_mm):
        raise InputError(source, "grasp.position_mm", "is required with a grasp")
    low, high = g.position_mm - g.width_mm / 2, g.position_mm + g.width_mm / 2
    if low < 0.0 or high > W:
        raise InputError(source, "grasp.position_mm", f"the jaws ({low:.4g} to {high:.4g} mm) "
                         f"must lie on the top edge, 0 to {W:.4g} mm")
    bite = sorted((s.entry_point_mm[0], s.desired_exit_mm[0]))
    clear = GRASP_BITE_CLEARANCE_MM
    if high > bite[0] - clear and low < bite[1] + clear:
        raise InputError(source, "grasp.position_mm", f"the jaws ({low:.4g} to {high:.4g} mm) "
                         f"overlap the bite ({bite[0]:.4g} to {bite[1]:.4g} mm, with "
                         f"{clear} mm clearance)")
