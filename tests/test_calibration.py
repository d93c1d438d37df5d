"""The thickness calibration finds the target and writes it into scenario files."""

import pytest

from stitchsim.errors import InputError
from stitchsim.insertion import simulate
from stitchsim.scenario import load_scenario, scenario_from_dict
from stitchsim.studies.calibration import calibrate_thickness, write_thickness

TEXT = """# a comment
name = "c"
[tissue]
width_mm = 50.0
height_mm = 25.0
thickness_mm = 8.0   # old
needle_spacing_mm = 1.25
[needle]
step_rad = 0.16
"""


def test_calibration_hits_the_target_and_the_file_keeps_its_text(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(TEXT)
    s = load_scenario(path)
    reference = simulate(s.with_values(**{"tissue.thickness_mm": 5.0})).exit_error_mm
    cal = calibrate_thickness(s, target_mm=reference, rtol=2e-3)
    assert abs(cal.exit_error_mm - reference) <= 2e-3 * reference
    assert cal.thickness_mm == pytest.approx(5.0, rel=0.05)
    write_thickness(path, cal.thickness_mm, "calibrated in a test")
    text = path.read_text()
    assert "# a comment" in text and "calibrated in a test" in text
    assert load_scenario(path).tissue.thickness_mm == pytest.approx(cal.thickness_mm, abs=1e-4)


def test_bad_target():
    s = scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0}})
    with pytest.raises(InputError, match="target"):
        calibrate_thickness(s, target_mm=-1.0)
