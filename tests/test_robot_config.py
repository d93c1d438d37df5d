"""Validation of the scenario's [robot] table."""

from __future__ import annotations

from pathlib import Path

import pytest

from stitchsim.errors import InputError
from stitchsim.robot.config import RobotConfig, robot_config_from_dict
from stitchsim.robot.scene_common import ARM_FILE

SOURCE = "scenarios/demo.toml"


def test_empty_table_gives_defaults() -> None:
    assert robot_config_from_dict({}, SOURCE) == RobotConfig()


def test_valid_table() -> None:
    config = robot_config_from_dict(
        {
            "base_offset_mm": [-500, -250.5, -400],
            "base_yaw_deg": 45,
            "step_time_s": 0.2,
            "grasp_from_swage_rad": 0.5,
            "arm_file": str(ARM_FILE),
        },
        SOURCE,
    )
    assert config.base_offset_mm == (-500.0, -250.5, -400.0)
    assert config.base_yaw_deg == 45.0 and isinstance(config.base_yaw_deg, float)
    assert config.step_time_s == 0.2
    assert config.grasp_from_swage_rad == 0.5
    assert config.arm_file == str(ARM_FILE.resolve())
    assert robot_config_from_dict(config.to_dict(), SOURCE) == config


def test_relative_arm_file_is_resolved_against_base_dir(tmp_path: Path) -> None:
    (tmp_path / "arm.xml").write_text(ARM_FILE.read_text())
    config = robot_config_from_dict({"arm_file": "arm.xml"}, SOURCE, base_dir=tmp_path)
    assert Path(config.arm_file) == (tmp_path / "arm.xml").resolve()


@pytest.mark.parametrize(
    ("table", "field", "words"),
    [
        ({"step_tme_s": 0.1}, "robot.step_tme_s", "unknown field"),
        ({"step_time_s": "fast"}, "robot.step_time_s", "must be a number"),
        ({"step_time_s": True}, "robot.step_time_s", "must be a number"),
        ({"step_time_s": 0}, "robot.step_time_s", "must be in (0"),
        ({"step_time_s": -0.1}, "robot.step_time_s", "must be in (0"),
        ({"step_time_s": float("nan")}, "robot.step_time_s", "finite"),
        ({"base_yaw_deg": 270}, "robot.base_yaw_deg", "[-180, 180]"),
        ({"base_offset_mm": [1, 2]}, "robot.base_offset_mm", "must be 3 numbers"),
        ({"base_offset_mm": [1, 2, "3"]}, "robot.base_offset_mm", "must be 3 numbers"),
        ({"base_offset_mm": [1e6, 0, 0]}, "robot.base_offset_mm", "in [-3000, 3000]"),
        ({"grasp_from_swage_rad": 2.0}, "robot.grasp_from_swage_rad", "must be in (0"),
        ({"grasp_from_swage_rad": 0.0}, "robot.grasp_from_swage_rad", "must be in (0"),
        ({"arm_file": 3}, "robot.arm_file", "must be a non-empty path"),
        ({"arm_file": "/no/such/arm.xml"}, "robot.arm_file", "no such file"),
    ],
)
def test_errors_name_source_and_field(table: dict, field: str, words: str) -> None:
    with pytest.raises(InputError) as caught:
        robot_config_from_dict(table, SOURCE)
    message = str(caught.value)
    assert message.startswith(f"{SOURCE}: {field}: ")
    assert words in message
    assert "\n" not in message


def test_not_a_table() -> None:
    with pytest.raises(InputError, match=r"^scenarios/demo.toml: robot: must be a table"):
        robot_config_from_dict([1, 2], SOURCE)  # type: ignore[arg-type]
