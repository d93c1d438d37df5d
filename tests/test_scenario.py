"""Scenario files: defaults, derived geometry, and one test per kind of input error."""

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stitchsim.errors import InputError
from stitchsim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER_OBJECTS = ["block_10x10", "block_5x10", "block_4x10", "block_3x10"]

VALID = """
name = "t"
[tissue]
width_mm = 100.0
height_mm = 50.0
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", PAPER_OBJECTS)
def test_paper_objects_load(name):
    s = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    assert s.tissue.width_mm == 100.0
    assert s.tissue.height_mm == {"block_10x10": 100, "block_5x10": 50, "block_4x10": 40,
                                  "block_3x10": 30}[name]
    assert s.tissue.clamped_edge == "right"
    # default bite: entry on the clamp side, exit toward the free edge, 2R apart
    assert s.entry_point_mm[0] == pytest.approx(25 + 8.88)
    assert s.desired_exit_mm[0] == pytest.approx(25 - 8.88)


def test_defaults_are_the_papers(tmp_path):
    s = load_scenario(write(tmp_path, VALID))
    assert (s.tissue.lam_MPa, s.tissue.mu_MPa) == (0.189151, 0.147688)
    assert (s.needle.radius_mm, s.needle.step_rad) == (8.88, 0.08)
    assert (s.needle.friction_N_per_mm, s.needle.cutting_force_N) == (0.0602, 0.7)
    assert s.bite.direction == "clockwise"


def test_counterclockwise_bite_mirrors(tmp_path):
    s = load_scenario(write(tmp_path, VALID + '[bite]\ndirection = "counterclockwise"\n'))
    assert s.entry_point_mm[0] == pytest.approx(25 - 8.88)
    assert s.desired_exit_mm[0] == pytest.approx(25 + 8.88)


@pytest.mark.parametrize(
    "text, field, what",
    [
        (VALID + "colour = 'red'\n", "colour", "unknown field"),
        (VALID + "[tissue.extra]\n", "tissue.extra", "unknown field"),
        (VALID.replace("[tissue]", "[tissue]\nstiffness = 1.0"), "tissue.stiffness",
         "unknown field"),
        (VALID.replace("height_mm = 50.0", ""), "tissue.height_mm", "missing"),
        (VALID.replace("50.0", '"fifty"'), "tissue.height_mm", "must be a number"),
        (VALID.replace("50.0", "true"), "tissue.height_mm", "must be a number"),
        (VALID + "[solver]\nmax_newton_iterations = 2.5\n", "solver.max_newton_iterations",
         "integer"),
        (VALID.replace("50.0", "-3.0"), "tissue.height_mm", "must be >= 0.001"),
        (VALID + "[needle]\nfriction_N_per_mm = -0.1\n", "needle.friction_N_per_mm",
         "must be in [0, 10000]"),
        (VALID + "[bite]\ndirection = 'sideways'\n", "bite.direction", "must be one of"),
        (VALID.replace("[tissue]", "[tissue]\nmaterial = 'rubber'"), "tissue.material",
         "must be one of"),
        (VALID + "[bite]\ncentre_x_mm = 95.0\n", "bite.centre_x_mm", "leaves the top edge"),
        (VALID.replace("50.0", "8.0"), "needle.radius_mm", "bottom of a"),
        (VALID + "[needle]\nradius_mm = 60.0\n", "needle.radius_mm", ""),
        (VALID.replace("[tissue]", "[tissue]\nneedle_spacing_mm = 0.7"),
         "tissue.needle_spacing_mm", "power of 2"),
        (VALID + "[robot]\nstep_time_s = -1.0\n", "robot.step_time_s", ""),
        (VALID + "[robot]\nwheels = 4\n", "robot.wheels", "unknown"),
    ],
)
def test_bad_field_names_file_field_and_problem(tmp_path, text, field, what):
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path)) and field in message and what in message


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_scenario(tmp_path / "nope.toml")


def test_toml_syntax_error(tmp_path):
    with pytest.raises(InputError, match="TOML syntax error"):
        load_scenario(write(tmp_path, VALID + "[tissue\n"))


def test_cli_bad_file_is_one_line_exit_2_no_traceback(tmp_path):
    path = write(tmp_path, VALID.replace("50.0", "-3.0"))
    out = subprocess.run([sys.executable, "-m", "stitchsim.cli", "run", str(path)],
                         capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "tissue.height_mm" in lines[0] and str(path) in lines[0]
    assert "Traceback" not in out.stderr


# ------------------------------------------------------ sizes the machine cannot hold
def one_line_error(path) -> str:
    with pytest.raises(InputError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    return message


def test_huge_width_is_refused_at_load_by_the_particle_limit(tmp_path):
    message = one_line_error(write(tmp_path, VALID.replace("100.0", "1e300")))
    assert "tissue" in message and "particles" in message and "60,000" in message


@pytest.mark.parametrize("spacing", [1e-12, 2.5 / 2**40, 2.5 / 2**8])
def test_tiny_needle_spacing_is_refused_at_load(tmp_path, spacing):
    """2.5 / 2^8 mm needs 2.7 million particles; 1e-12 and 2.5 / 2^40 mm are more than the
    30 refinement levels below spacing_mm = 2.5 that a scenario may ask for."""
    text = VALID.replace("[tissue]", f"[tissue]\nneedle_spacing_mm = {spacing!r}")
    message = one_line_error(write(tmp_path, text))
    assert "tissue" in message and "needle_spacing_mm" in message


def test_particle_estimate_is_the_count_of_the_built_particles():
    from stitchsim.insertion import needle_zones
    from stitchsim.rkpm.model import graded_particle_count, graded_particles
    from stitchsim.scenario import MAX_PARTICLES, estimated_particle_count

    base = load_scenario(ROOT / "scenarios" / "block_10x10.toml")
    cases = [load_scenario(ROOT / "scenarios" / f"{name}.toml") for name in PAPER_OBJECTS]
    cases += [base.with_values(**{"tissue.width_mm": 97.3, "tissue.height_mm": 41.9,
                                  "bite.centre_x_mm": 31.0}),
              base.with_values(**{"needle.preset": "CT-1", "tissue.spacing_mm": 5.0}),
              base.with_values(**{"tissue.needle_spacing_mm": 0.3125}),
              base.with_values(**{"tissue.track_spacing_mm": 0.15625})]
    for s in cases:
        t = s.tissue
        particles, _ = graded_particles(t.width_mm, t.height_mm, t.spacing_mm, needle_zones(s))
        assert estimated_particle_count(s) == len(particles) <= MAX_PARTICLES
    assert graded_particle_count(1e300, 1.0, 1e-300, []) == float("inf")


@pytest.mark.parametrize("direction", ["clockwise", "counterclockwise"])
def test_track_zones_cover_the_path_but_the_entry(direction):
    """The track zones (``tissue.track_spacing_mm`` below the needle zone's spacing) lie
    inside the finest needle zone, each finer one inside the one before by two of that
    one's spacings, cover the desired exit and the needle circle's lowest point, and stop
    TRACK_ZONE_ENTRY_CLEARANCE_MM short of the entry."""
    from stitchsim.scenario import (
        TRACK_ZONE_ENTRY_CLEARANCE_MM,
        needle_zones,
        physics_digest,
        track_levels,
        track_zones,
    )

    base = load_scenario(ROOT / "scenarios" / "block_10x10.toml").with_values(
        **{"bite.direction": direction})
    assert track_zones(base) == [] and track_levels(base.tissue) == 0
    s = base.with_values(**{"tissue.track_spacing_mm": 0.15625})
    zones = track_zones(s)
    assert len(zones) == track_levels(s.tissue) == 2
    assert needle_zones(s) == needle_zones(base) + zones
    entry_x, exit_x = s.entry_point_mm[0], s.desired_exit_mm[0]
    bottom = s.tissue.height_mm - s.needle.radius_mm
    outer = needle_zones(base)[-1]
    clearance = TRACK_ZONE_ENTRY_CLEARANCE_MM
    for (x0, x1, y0, y1), (u0, u1, v0, _), gap in zip(zones, [outer, zones[0]],
                                                       [1.25, 0.625], strict=True):
        assert y1 == s.tissue.height_mm and y0 == pytest.approx(v0 + gap) and y0 < bottom
        assert x0 < exit_x < x1
        if entry_x > exit_x:
            assert x0 == pytest.approx(u0 + gap) and x1 <= entry_x - clearance + 1e-9
        else:
            assert x1 == pytest.approx(u1 - gap) and x0 >= entry_x + clearance - 1e-9
    # without a track zone its spacing is not part of the physics (stored verdicts hold)
    assert physics_digest(base) == physics_digest(
        base.with_values(**{"tissue.track_spacing_mm": 1.25}))
    assert physics_digest(s) != physics_digest(base)


SMALL_NEEDLE = """
[needle]
radius_mm = 1.0
step_rad = 0.5
wire_diameter_mm = 0.2
cutting_radius_mm = 0.2
breakthrough_mm = 0.1
"""


def test_the_step_may_halve_where_the_track_zones_keep_pace():
    """The lock rule (the path's particles at most 1.5 track segments apart) reads the track
    zones' spacing where there are any."""
    base = load_scenario(ROOT / "scenarios" / "block_10x10.toml")
    with pytest.raises(InputError, match="needle_spacing_mm.*lock"):
        base.with_values(**{"needle.step_rad": 0.04})
    base.with_values(**{"needle.step_rad": 0.04, "tissue.track_spacing_mm": 0.3125})
    with pytest.raises(InputError, match="track_spacing_mm.*lock"):
        base.with_values(**{"needle.step_rad": 0.02, "tissue.track_spacing_mm": 0.3125})


@pytest.mark.parametrize("spacing,needle,problem", [
    (0.2, "", "power of 2"),
    (0.3125, SMALL_NEEDLE, "narrower than 4 spacings")])
def test_a_track_spacing_that_grades_nothing_is_refused(tmp_path, spacing, needle, problem):
    text = VALID.replace("[tissue]", f"[tissue]\ntrack_spacing_mm = {spacing!r}") + needle
    message = one_line_error(write(tmp_path, text))
    assert "tissue.track_spacing_mm" in message and problem in message, message


# ------------------------------------------------------------------ files it names
def test_a_missing_arm_file_is_refused_when_the_scenario_is_made(tmp_path):
    """At load (the [robot] table) and for a scenario changed in code: not only once the
    robot scene is built after the simulation."""
    from stitchsim.robot.config import RobotConfig

    missing = tmp_path / "no_arm.xml"
    message = one_line_error(write(tmp_path, VALID + f"[robot]\narm_file = '{missing}'\n"))
    assert "robot.arm_file" in message and "no such file" in message
    s = load_scenario(write(tmp_path, VALID))
    with pytest.raises(InputError, match="robot.arm_file: no such file"):
        s.replace(robot=RobotConfig(arm_file=str(missing)))
    with pytest.raises(InputError, match="robot.arm_file"):
        s.replace(robot=RobotConfig(arm_file=str(tmp_path)))  # a folder


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files without read permission")
def test_an_unreadable_arm_file_is_refused_at_load(tmp_path):
    arm = tmp_path / "arm.xml"
    arm.write_text("<mujoco/>")
    arm.chmod(0)
    try:
        message = one_line_error(write(tmp_path, VALID + "[robot]\narm_file = 'arm.xml'\n"))
    finally:
        arm.chmod(0o600)
    assert "robot.arm_file" in message and "cannot read" in message


@pytest.mark.skipif(not Path("/proc/self/mem").is_file(), reason="needs Linux procfs")
def test_an_arm_file_that_exists_but_cannot_be_read_is_refused_at_load(tmp_path):
    """/proc/self/mem is a file whose first byte cannot be read (EIO), even by root."""
    text = VALID + "[robot]\narm_file = '/proc/self/mem'\n"
    message = one_line_error(write(tmp_path, text))
    assert "robot.arm_file" in message and "cannot read /proc/self/mem" in message


# ------------------------------------------------------------------- needle presets
def test_needle_preset_sets_radius_arc_and_wire(tmp_path):
    from stitchsim.needles import NEEDLE_PRESETS

    ct1 = NEEDLE_PRESETS["CT-1"]
    s = load_scenario(write(tmp_path, VALID + "[needle]\npreset = 'CT-1'\n"))
    assert s.needle.preset == "CT-1"
    assert (s.needle.radius_mm, s.needle.arc_rad, s.needle.wire_diameter_mm) == (
        ct1.radius_mm, ct1.arc_rad, ct1.wire_diameter_mm)
    assert s.desired_exit_mm[0] == pytest.approx(25 - ct1.radius_mm)
    # explicit values win over the preset's
    s = load_scenario(write(tmp_path, VALID + "[needle]\npreset = 'CT-1'\nradius_mm = 10.0\n"))
    assert (s.needle.radius_mm, s.needle.wire_diameter_mm) == (10.0, ct1.wire_diameter_mm)
    # in code, setting the preset brings its geometry too; the SH default is the paper's
    sh = load_scenario(write(tmp_path, VALID))
    assert (sh.needle.preset, sh.needle.radius_mm) == ("SH", 8.88)
    assert sh.with_values(**{"needle.preset": "CT-1"}).needle.radius_mm == ct1.radius_mm
    # and the dict round trip keeps it
    from stitchsim.scenario import scenario_from_dict

    assert scenario_from_dict(s.to_dict(), "again") == dataclasses.replace(s, source="again")


@pytest.mark.parametrize("needle, what", [
    ("preset = 'XL'", "must be one of SH, CT-1"),
    ("arc_rad = 3.0", "must be in [pi, 2 pi)"),
    ("arc_rad = 6.2832", "must be in [pi, 2 pi)"),
    ("wire_diameter_mm = 0.0", "must be in [0.001, 25]"),
    ("wire_diameter_mm = 2.5", "below a quarter of the needle radius"),
])
def test_bad_needle_geometry(tmp_path, needle, what):
    message = one_line_error(write(tmp_path, VALID + f"[needle]\n{needle}\n"))
    field = "needle." + needle.split(" ")[0]
    assert f": {field}: " in message and what in message


def test_an_arc_above_a_half_circle_is_accepted(tmp_path):
    s = load_scenario(write(tmp_path, VALID + "[needle]\narc_rad = 4.71\n"))
    assert s.needle.arc_rad == 4.71


# ------------------------------------------------------------------------ thickness
def test_a_scenario_without_thickness_gets_the_calibrated_one(tmp_path):
    from stitchsim.scenario import DEFAULT_THICKNESS_MM

    paper = load_scenario(ROOT / "scenarios" / "block_10x10.toml")
    s = load_scenario(write(tmp_path, VALID))
    assert s.tissue.thickness_mm == paper.tissue.thickness_mm == DEFAULT_THICKNESS_MM


#: Numeric fields bounded by a check against the block or the particle count instead of a
#: range of their own (each has a test above or below).
RELATIVELY_BOUNDED = {("TissueSpec", "width_mm"), ("TissueSpec", "height_mm"),
                      ("BiteSpec", "centre_x_mm"), ("GraspSpec", "position_mm")}


def test_every_number_of_a_scenario_has_both_bounds():
    from stitchsim.config import rule_of
    from stitchsim.robot.config import GrasperConfig, RobotConfig
    from stitchsim.scenario import (
        BiteSpec,
        GraspSpec,
        NeedleSpec,
        SolverSpec,
        TissueSpec,
    )

    unbounded = []
    for cls in (TissueSpec, NeedleSpec, BiteSpec, SolverSpec, GraspSpec, RobotConfig,
                GrasperConfig):
        for f in dataclasses.fields(cls):
            rule = rule_of(f)
            if rule.choices is not None or f.type in ("str", "str | None", "bool"):
                continue
            if "float" not in str(f.type) and "int" not in str(f.type):
                continue
            low = rule.ge is not None or rule.gt is not None
            high = rule.le is not None or rule.lt is not None
            if (cls.__name__, f.name) in RELATIVELY_BOUNDED:
                continue
            if not (low and high):
                unbounded.append(f"{cls.__name__}.{f.name}")
    assert unbounded == []


@pytest.mark.parametrize("section, line, field", [
    ("solver", "max_newton_iterations = 100000000000000000", "solver.max_newton_iterations"),
    ("solver", "constraint_tol_mm = 1e-300", "solver.constraint_tol_mm"),
    ("tissue", "lam_MPa = 1e300", "tissue.lam_MPa"),
    ("tissue", "thickness_mm = 1e-300", "tissue.thickness_mm"),
    ("needle", "cutting_force_N = 1e300", "needle.cutting_force_N"),
    ("needle", "radius_mm = 1e300", "needle.radius_mm"),
])
def test_a_number_out_of_its_bounds_is_refused_at_load(tmp_path, section, line, field):
    text = VALID + f"[{section}]\n{line}\n" if section != "tissue" else VALID.replace(
        "[tissue]", f"[tissue]\n{line}")
    message = one_line_error(write(tmp_path, text))
    assert f": {field}: must be" in message


def test_grasp_width_and_force_limit_are_bounded(tmp_path):
    grasp = "[grasp]\nposition_mm = 8.0\n"
    for line, field in (("width_mm = 1e-300", "grasp.width_mm"),
                        ("force_limit_N = 1e300", "grasp.force_limit_N")):
        message = one_line_error(write(tmp_path, VALID + grasp + line + "\n"))
        assert f": {field}: must be" in message
