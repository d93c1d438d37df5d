"""`stitchsim feasibility` on the planned 3x10 stitch with the default robot placement."""

import json
from pathlib import Path

import pytest

from stitchsim.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_planned_3x10_stitch_is_feasible(tmp_path, capsys):
    out = tmp_path / "f.json"
    traj = tmp_path / "q.csv"
    rc = main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--plan", "open-loop",
               "--json", str(out), "--trajectory", str(traj), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    report = json.loads(out.read_text())
    assert report["verdict"] == "feasible" and report["plan"] == "open-loop"
    assert len(report["waypoints"]) >= 5 * 20
    header = traj.read_text().splitlines()[0]
    assert "theta_rad" in header and "joint1" in header


def test_bad_trajectory_suffix_is_exit_2(tmp_path, capsys):
    rc = main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--trajectory",
               str(tmp_path / "q.txt")])
    assert rc == 2
    assert not (tmp_path / "q.txt").exists()


def test_scene_out_reproduces_the_checked_needle_poses(tmp_path, monkeypatch, capsys):
    import mujoco
    import numpy as np

    from stitchsim.results import load_result
    from tests.render_support import stored_3x10

    stored = stored_3x10(str(tmp_path))
    traj, scene_xml = tmp_path / "q.json", tmp_path / "out" / "scene.xml"
    scene_xml.parent.mkdir()
    rc = main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--from-result",
               str(stored), "--trajectory", str(traj), "--scene-out", str(scene_xml),
               "--quiet"])
    assert rc in (0, 1), capsys.readouterr().err
    waypoints = json.loads(traj.read_text())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the written scene stands alone
    model = mujoco.MjModel.from_xml_path(str(scene_xml))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    qpos = [model.jnt_qposadr[model.joint(name).id] for name in waypoints["joint_names"]]
    centre, tip = model.site("needle_centre").id, model.site("needle_tip").id
    centre_offset, tip_offset = [], []
    for waypoint in waypoints["waypoints"]:
        data.qpos[qpos] = waypoint["q"]
        mujoco.mj_kinematics(model, data)
        centre_offset.append(np.linalg.norm(data.site_xpos[centre]
                                            - waypoint["needle_centre_world_m"]))
        tip_offset.append(np.linalg.norm(data.site_xpos[tip] - waypoint["needle_tip_world_m"]))
    # every executed pose (the creep poses a later step replaced included), from the entry
    assert len(centre_offset) == 5 * len(load_result(stored).path) + 1
    assert max(centre_offset) < 1e-6 and max(tip_offset) < 1e-6
    # The needle is the scenario's (SH): tip 8.88 mm from the centre.
    assert np.linalg.norm(data.site_xpos[tip] - data.site_xpos[centre]) == pytest.approx(
        8.88e-3, abs=1e-12)


def test_scene_out_must_be_xml(tmp_path, capsys):
    rc = main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--scene-out",
               str(tmp_path / "scene.mjcf")])
    assert rc == 2
    assert "--scene-out" in capsys.readouterr().err
    assert not (tmp_path / "scene.mjcf").exists()
