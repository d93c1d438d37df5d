"""Scenario files: defaults, derived geometry, and one test per kind of input error."""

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
        (VALID.replace("50.0", "-3.0"), "tissue.height_mm", "must be > 0"),
        (VALID + "[needle]\nfriction_N_per_mm = -0.1\n", "needle.friction_N_per_mm", ">= 0"),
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
