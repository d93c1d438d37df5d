"""Two arms: the forceps on a second Panda, joint IK of needle and grasp, per-arm checks."""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stitchsim.cli import main
from stitchsim.errors import InputError
from stitchsim.robot.config import GrasperConfig, RobotConfig, robot_config_from_dict
from stitchsim.robot.feasibility import (
    check_feasibility,
    feasibility_report_lines,
    feasibility_scene,
)
from stitchsim.robot.frames import rotation_angle_between, rotations_to_quats
from stitchsim.robot.scene import build_scene, write_scene_xml
from stitchsim.robot.scene_common import TissueBlock
from stitchsim.robot.stitch import Stitch, synthetic_stitch

ROOT = Path(__file__).resolve().parents[1]
BLOCK_3X10 = TissueBlock(100.0, 30.0, 4.5506)
GRASP_X_MM = 13.0


def grasped(stitch: Stitch, height_mm: float, pull_mm=(0.0, 0.0)) -> Stitch:
    """``stitch`` with the forceps' jaws at (13, H), pulled linearly by ``pull_mm``."""
    progress = np.linspace(0.0, 1.0, len(stitch.theta_rad))[:, None]
    centre = np.array([GRASP_X_MM, height_mm]) + progress * np.asarray(pull_mm)
    force = np.column_stack([-0.3 * np.sin(np.pi * progress[:, 0]),
                             0.5 * np.sin(np.pi * progress[:, 0])])
    return dataclasses.replace(stitch, grasp_centre_mm=centre, grasp_force_N=force,
                               grasp_width_mm=3.0)


@functools.lru_cache(maxsize=1)
def two_arm_run():
    stitch = grasped(synthetic_stitch(30.0, with_loads=True), 30.0, pull_mm=(-1.0, 0.5))
    report, trajectory = check_feasibility(stitch, BLOCK_3X10)
    return stitch, report, trajectory


def test_default_two_arm_stitch_is_feasible_and_reports_both_arms() -> None:
    stitch, report, trajectory = two_arm_run()
    assert report.verdict == "feasible", report.detail
    assert report.grasper is not None and len(report.grasper.waypoints) == len(trajectory)
    assert len(trajectory.joint_names) == 14
    assert report.grasper.joint_names == tuple(f"grasper_joint{k}" for k in range(1, 8))
    assert report.arm_to_arm["min_distance_m"] > 0.005
    assert min(report.grasper.summary["min_joint_margin_rad"].values()) > 0.3
    data = report.to_dict()
    assert data["arm"] is None and data["grasper"]["summary"]["max_torque_ratio"] < 1.0
    json.dumps(data)
    lines = feasibility_report_lines(report)
    assert any(line.startswith("  grasper arm: min clearance") for line in lines)
    assert any("arm-arm" in line for line in lines)


def test_written_joints_reproduce_needle_and_grasp_poses(tmp_path: Path) -> None:
    stitch, _, trajectory = two_arm_run()
    scene = feasibility_scene(stitch, BLOCK_3X10)
    scene_file = write_scene_xml(scene, tmp_path / "scene.xml")
    path = trajectory.write_json(tmp_path / "q.json")
    written = json.loads(path.read_text())
    model = mujoco.MjModel.from_xml_path(str(scene_file))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    columns = [model.jnt_qposadr[model.joint(name).id] for name in written["joint_names"]]
    needle, grasp = model.site("needle_centre").id, model.site("grasp_centre").id
    rows = written["waypoints"]
    for row in rows:
        data.qpos[columns] = row["q"]
        mujoco.mj_kinematics(model, data)
        for site, key in ((needle, "needle_centre_world_m"), (grasp, "grasp_centre_world_m")):
            assert np.linalg.norm(data.site_xpos[site] - row[key]) < 1e-9
    # ... and they are the plan's poses through the one tissue-to-world map (IK tolerance)
    frame = scene.frame
    needle_target, needle_quat = frame.needle_pose_to_world(trajectory.centre_mm,
                                                            trajectory.theta_rad)
    got = np.array([r["needle_centre_world_m"] for r in rows])
    assert np.linalg.norm(got - needle_target, axis=1).max() < 1e-5
    assert rotation_angle_between(np.array([r["needle_quat_world"] for r in rows]),
                                  needle_quat).max() < 1e-4
    grasp_mm = np.array([r["grasp_centre_mm"] for r in rows])
    np.testing.assert_allclose(grasp_mm[[0, -1]], stitch.grasp_centre_mm[[0, -1]], atol=1e-12)
    got = np.array([r["grasp_centre_world_m"] for r in rows])
    assert np.linalg.norm(got - frame.points_to_world(grasp_mm), axis=1).max() < 1e-5
    jaws_quat = rotations_to_quats(frame.world_R_tissue[None])
    assert rotation_angle_between(np.array([r["grasp_quat_world"] for r in rows]),
                                  jaws_quat).max() < 1e-4


@pytest.mark.slow  # 15-40 s of IK on this machine
def test_grasp_out_of_the_second_arms_reach_is_unreachable_for_the_grasper() -> None:
    stitch = grasped(synthetic_stitch(30.0), 30.0)
    config = RobotConfig(grasper=GrasperConfig((-550.0, 0.0, 2500.0), 130.0))  # 2.5 m away
    report, _ = check_feasibility(stitch, BLOCK_3X10, config)
    assert report.verdict == "infeasible" and report.reason == "unreachable"
    assert report.arm == "grasper" and report.first_failing_waypoint == 0
    assert report.grasper is not None and "unreachable" in report.grasper.waypoints[0].failures
    assert not report.waypoints[0].failures  # the needle arm itself is fine
    line = feasibility_report_lines(report)[1]
    assert "waypoint 0" in line and "grasper arm: unreachable" in line


@pytest.mark.slow  # 25-40 s of IK on this machine
def test_bases_that_make_the_arms_cross_are_arm_collision() -> None:
    stitch = grasped(synthetic_stitch(30.0), 30.0)
    # The grasper stands 130 mm beside the needle arm, turned the same way: the elbows meet.
    config = RobotConfig(grasper=GrasperConfig((-420.0, -300.0, -450.0), 52.0))
    report, _ = check_feasibility(stitch, BLOCK_3X10, config)
    assert report.verdict == "infeasible" and report.reason == "arm_collision"
    assert report.arm == "both"
    first = report.first_failing_waypoint
    assert first is not None
    assert report.waypoints[first].arm_distance_m < 0.0
    assert "(needle arm)" in report.detail and "(grasper)" in report.detail
    line = feasibility_report_lines(report)[1]
    assert f"waypoint {first}" in line and "both arms: arm_collision" in line


def test_a_plan_without_grasp_builds_the_one_arm_scene() -> None:
    one = build_scene(BLOCK_3X10)
    two = build_scene(BLOCK_3X10, grasp_width_mm=3.0)
    assert one.grasper is None and one.arms == ("needle",) and len(one.arm_pairs) == 0
    assert one.model.nu == 7 and two.model.nu == 14 and two.arms == ("needle", "grasper")
    # The needle arm's collision pairs are the same geoms in both scenes.
    assert one.collision_geom_names == two.collision_geom_names[: len(one.collision_pairs)]
    stitch = synthetic_stitch(30.0, with_loads=True)
    report, trajectory = check_feasibility(stitch, BLOCK_3X10)
    data = report.to_dict()
    assert trajectory.grasp is None and "grasper" not in data and "arm" not in data
    assert "arm_distance_m" not in data["waypoints"][0]
    assert set(data["summary"]) == {
        "waypoints", "max_position_error_m", "max_orientation_error_rad",
        "max_ik_iterations_after_first", "initial_ik_iterations", "min_joint_margin_rad",
        "max_velocity_ratio", "min_distance_m", "min_singular_value_m", "min_manipulability",
        "max_tracking_error_mm", "max_torque_ratio"}


def test_grasp_needs_the_two_arm_scene() -> None:
    from stitchsim.robot.ik import solve_stitch_ik

    with pytest.raises(ValueError, match="second arm"):
        solve_stitch_ik(build_scene(BLOCK_3X10), grasped(synthetic_stitch(30.0), 30.0))


@pytest.mark.parametrize(
    ("table", "field", "words"),
    [
        ({"grasper": {"base_yaw_deg": 200}}, "robot.grasper.base_yaw_deg", "[-180, 180]"),
        ({"grasper": {"base_offset_mm": [1, 2]}}, "robot.grasper.base_offset_mm", "3 numbers"),
        ({"grasper": {"base_offset_mm": [0, 0, 1e5]}}, "robot.grasper.base_offset_mm",
         "[-3000, 3000]"),
        ({"grasper": {"bse_yaw_deg": 3}}, "robot.grasper.bse_yaw_deg", "unknown field"),
        ({"grasper": 3}, "robot.grasper", "must be a table"),
    ],
)
def test_bad_grasper_values_are_one_line_errors(table, field, words) -> None:
    with pytest.raises(InputError) as info:
        robot_config_from_dict(table, "s.toml")
    text = str(info.value)
    assert text.startswith(f"s.toml: {field}: ") and words in text and "\n" not in text


def test_grasper_table_round_trips_and_default_is_left_out() -> None:
    config = robot_config_from_dict({"grasper": {"base_offset_mm": [-500, 0, 400],
                                                 "base_yaw_deg": 120}}, "s.toml")
    assert config.grasper == GrasperConfig((-500.0, 0.0, 400.0), 120.0)
    assert robot_config_from_dict(config.to_dict(), "s.toml") == config
    assert "grasper" not in RobotConfig().to_dict()


def test_grasper_base_inside_the_table_is_refused() -> None:
    config = RobotConfig(grasper=GrasperConfig((0.0, -100.0, 200.0), 0.0))
    with pytest.raises(InputError, match="robot.grasper.base_offset_mm: .* inside the table"):
        build_scene(BLOCK_3X10, config, grasp_width_mm=3.0)


def test_bad_grasper_table_in_a_scenario_is_exit_2(tmp_path: Path, capsys) -> None:
    text = (ROOT / "scenarios" / "block_3x10.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n[robot.grasper]\nbase_yaw_deg = 999\n")
    assert main(["feasibility", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "robot.grasper.base_yaw_deg" in err and str(bad) in err


@functools.lru_cache(maxsize=1)
def grasped_3x10_json(folder: str) -> Path:
    """The unplanned 3x10 stitch with the jaws holding the surface at x = 13 mm, written
    as JSON like ``run --json`` plus the keys plan-stitch adds (simulated once)."""
    from stitchsim.planning.runner import run_plan
    from stitchsim.results import write_json
    from stitchsim.scenario import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "block_3x10.toml").with_values(
        **{"grasp.position_mm": GRASP_X_MM})
    result = run_plan(scenario, "none")
    assert result.path.grasp is not None
    path = Path(folder) / "p.json"
    write_json(path, {**result.to_dict(), "strategy": "grasp", "grasp": {"x": GRASP_X_MM}})
    return path


@pytest.mark.slow
def test_feasibility_from_a_json_result_with_a_grasp(tmp_path: Path, capsys) -> None:
    source = grasped_3x10_json(str(tmp_path))
    scenario_file = tmp_path / "s.toml"
    scenario_file.write_text((ROOT / "scenarios" / "block_3x10.toml").read_text()
                             + "\n[grasp]\nposition_mm = 13.0\n")
    out, traj = tmp_path / "f.json", tmp_path / "q.json"
    rc = main(["feasibility", str(scenario_file), "--from-result", str(source), "--json",
               str(out), "--trajectory", str(traj), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    report = json.loads(out.read_text())
    assert report["verdict"] == "feasible" and "grasper" in report
    written = json.loads(traj.read_text())
    assert len(written["joint_names"]) == 14
    assert "grasp_centre_world_m" in written["waypoints"][0]
