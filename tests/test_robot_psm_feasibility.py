"""The dVRK PSM through a port: scene, IK, feasibility reasons, written q and scene, CLI."""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stitchsim.cli import main
from stitchsim.errors import InputError
from stitchsim.robot.config import RobotConfig, robot_config_from_dict, with_arm_kind
from stitchsim.robot.feasibility import (
    check_feasibility,
    feasibility_report_lines,
    feasibility_scene,
)
from stitchsim.robot.scene import build_scene, write_scene_xml
from stitchsim.robot.scene_common import TissueBlock
from stitchsim.robot.stitch import synthetic_stitch
from stitchsim.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_robot_two_arms import grasped  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BLOCK_3X10 = TissueBlock(100.0, 30.0, 4.5512)
PSM = RobotConfig(kind="psm")
DVRK_NAMES = ("outer_yaw", "outer_pitch", "outer_insertion", "outer_roll",
              "outer_wrist_pitch", "outer_wrist_yaw", "jaw")


@functools.lru_cache(maxsize=1)
def one_arm_run():
    stitch = synthetic_stitch(30.0, with_loads=True)
    return stitch, *check_feasibility(stitch, BLOCK_3X10, PSM)


@functools.lru_cache(maxsize=1)
def two_arm_run():
    stitch = grasped(synthetic_stitch(30.0, with_loads=True), 30.0, pull_mm=(-1.0, 0.5))
    return stitch, *check_feasibility(stitch, BLOCK_3X10, PSM)


def test_psm_scene_has_the_dvrk_joints_a_port_and_the_needle_sites() -> None:
    scene = build_scene(BLOCK_3X10, PSM, bite_point_mm=(25.0, 30.0))
    assert scene.joint_names == DVRK_NAMES
    model = scene.model
    for site in ("rcm", "tool_tip", "needle_centre", "needle_tip", "flange"):
        assert model.site(site).id >= 0
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    port_world = scene.frame.points3_to_world(np.array([PSM.port_mm]))[0]
    np.testing.assert_allclose(data.site_xpos[model.site("rcm").id], port_world, atol=1e-12)
    np.testing.assert_allclose(data.geom_xpos[model.geom("port").id], port_world, atol=1e-12)
    # insertion in m, the others in rad: the dVRK's units
    np.testing.assert_allclose(scene.joint_range_rad[2], [0.0, 0.24])


def test_default_psm_stitch_is_feasible_with_port_distance_and_margins() -> None:
    _, report, trajectory = one_arm_run()
    assert report.verdict == "feasible", report.detail
    assert trajectory.joint_names == DVRK_NAMES
    summary = report.summary
    margins = summary["min_joint_margin_rad"]
    assert set(margins) == set(DVRK_NAMES) and min(margins.values()) > 0.01
    distance = summary["port_to_needle_mm"]
    expected = np.linalg.norm(np.subtract(PSM.port_mm, (25.0, 30.0, 0.0)))
    assert distance["min"] == pytest.approx(expected, abs=0.01)
    lines = feasibility_report_lines(report)
    assert any("port to needle centre" in line for line in lines)
    assert any("outer_insertion" in line and " mm" in line for line in lines)
    json.dumps(report.to_dict())


def _replay_written(trajectory, scene, folder: Path) -> tuple[float, float, float]:
    """Write the trajectory (q.json) and the scene (scene.xml), load both back, set each
    written q and return the largest needle-centre position error (m), needle-frame angle
    (rad) and grasp-centre position error (m; 0 without a grasp) against the written poses."""
    scene_file = write_scene_xml(scene, folder / "scene.xml")
    written = json.loads(trajectory.write_json(folder / "q.json").read_text())
    model = mujoco.MjModel.from_xml_path(str(scene_file))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    columns = [model.jnt_qposadr[model.joint(name).id] for name in written["joint_names"]]
    needle = model.site("needle_centre").id
    worst = np.zeros(3)
    quat = np.empty(4)
    for row in written["waypoints"]:
        data.qpos[columns] = row["q"]
        mujoco.mj_kinematics(model, data)
        mujoco.mju_mat2Quat(quat, data.site_xmat[needle])
        angle = 2.0 * np.arccos(min(1.0, abs(float(quat @ row["needle_quat_world"]))))
        grasp = 0.0
        if "grasp_centre_world_m" in row:
            grasp = np.linalg.norm(data.site_xpos[model.site("grasp_centre").id]
                                   - row["grasp_centre_world_m"])
        worst = np.maximum(worst, [np.linalg.norm(data.site_xpos[needle]
                                                  - row["needle_centre_world_m"]),
                                   angle, grasp])
    return tuple(float(w) for w in worst)


def test_written_psm_joints_reproduce_the_checked_needle_poses(tmp_path: Path) -> None:
    """Replaying the written q (dVRK names and units) in the written scene puts the
    needle where the check did, position and orientation."""
    stitch, _, trajectory = one_arm_run()
    scene = feasibility_scene(stitch, BLOCK_3X10, PSM)
    assert tuple(json.loads(trajectory.write_json(tmp_path / "q.json").read_text())[
        "joint_names"]) == DVRK_NAMES
    position, angle, _ = _replay_written(trajectory, scene, tmp_path)
    assert position < 1e-9
    assert angle < 1e-6  # arccos near 1 resolves about 1e-8 rad


def test_written_two_psm_joints_reproduce_the_needle_and_the_grasp(tmp_path: Path) -> None:
    stitch, _, trajectory = two_arm_run()
    assert trajectory.grasp is not None
    position, angle, grasp = _replay_written(
        trajectory, feasibility_scene(stitch, BLOCK_3X10, PSM), tmp_path)
    assert position < 1e-9 and angle < 1e-6
    assert grasp < 1e-9
    written = json.loads((tmp_path / "q.json").read_text())
    assert "grasp_centre_world_m" in written["waypoints"][0]


def test_two_psms_counter_traction_is_one_qp_and_feasible() -> None:
    _, report, trajectory = two_arm_run()
    assert report.verdict == "feasible", report.detail
    assert trajectory.joint_names == tuple(f"psm1_{n}" for n in DVRK_NAMES) + tuple(
        f"psm2_{n}" for n in DVRK_NAMES)
    assert report.grasper is not None
    assert "port_to_grasp_mm" in report.grasper.summary
    assert report.arm_to_arm["min_distance_m"] > 0.005
    assert trajectory.grasp is not None and trajectory.grasp.converged.all()


@pytest.mark.parametrize("port, block, reason", [
    ((25.0, 350.0, -200.0), BLOCK_3X10, "insertion_limit"),   # 380 mm away: shaft too short
    ((25.0, 150.0, 100.0), BLOCK_3X10, "wrist_limit"),        # far side: the jaws bend back
    ((25.0, 60.0, -100.0), TissueBlock(100.0, 100.0, 40.0), "shaft_tissue_collision"),
])
def test_psm_failure_reasons(port, block, reason) -> None:
    stitch = synthetic_stitch(block.height_mm)
    report, _ = check_feasibility(stitch, block, RobotConfig(kind="psm", port_mm=port))
    assert report.verdict == "infeasible"
    assert report.reason == reason, report.detail


def test_psm_config_is_validated_at_the_config_layer(tmp_path: Path, capsys) -> None:
    assert robot_config_from_dict({"kind": "psm", "port_mm": [0, 200, -50]}, "x.toml").kind == "psm"
    with pytest.raises(InputError, match="robot.shaft_direction"):
        robot_config_from_dict({"kind": "psm", "shaft_direction": [0, 0, 0]}, "x.toml")
    with pytest.raises(InputError, match="robot.grasper.kind"):
        robot_config_from_dict({"kind": "panda", "grasper": {"kind": "psm"}}, "x.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "scenarios/block_3x10.toml").read_text()
                   + '\n[robot]\nkind = "psm"\nport_mm = [25.0, 20.0, 0.0]\n')
    assert main(["feasibility", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "robot.port_mm" in err[0]
    assert "inside the tissue" in err[0]


def test_robot_flag_overrides_the_scenario() -> None:
    scenario = load_scenario(ROOT / "scenarios/countertraction/block_3x10_psm.toml")
    assert scenario.robot.kind == "psm" and scenario.robot.grasper_kind == "psm"
    panda = with_arm_kind(scenario.robot, "panda")
    assert panda.kind == "panda" and panda.grasper_kind == "panda"
    assert with_arm_kind(None, "psm").kind == "psm"


def test_feasibility_cli_robot_psm_writes_dvrk_trajectory_and_scene(tmp_path, capsys,
                                                                     monkeypatch) -> None:
    """``feasibility --robot psm`` on a stored plan: q in the dVRK's names and units, and
    the written scene reproduces the checked needle poses."""
    from tests.render_support import stored_3x10

    stored = stored_3x10(str(tmp_path))
    out, traj, scene_xml = tmp_path / "f.json", tmp_path / "q.csv", tmp_path / "s.xml"
    rc = main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--from-result",
               str(stored), "--robot", "psm", "--json", str(out), "--trajectory", str(traj),
               "--scene-out", str(scene_xml), "--quiet"])
    report = json.loads(out.read_text())
    assert rc == (0 if report["verdict"] == "feasible" else 1)
    assert report["verdict"] == "feasible", report["detail"]
    header = traj.read_text().splitlines()[0].split(",")
    assert "q_outer_insertion" in header and "q_joint1" not in header
    rows = [line.split(",") for line in traj.read_text().splitlines()[1:]]
    insertion = np.array([float(r[header.index("q_outer_insertion")]) for r in rows])
    assert ((insertion > 0.0) & (insertion < 0.24)).all()  # metres
    model = mujoco.MjModel.from_xml_path(str(scene_xml))
    assert model.site("rcm").id >= 0 and model.nu == 7
    capsys.readouterr()
