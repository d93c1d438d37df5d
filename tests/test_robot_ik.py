"""IK along a stitch: the written joint trajectory reproduces the needle poses."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stitchsim.robot.frames import rotation_angle_between, rotations_to_quats
from stitchsim.robot.ik import IkSettings, solve_stitch_ik
from stitchsim.robot.scene import RobotScene, build_scene
from stitchsim.robot.scene_common import TissueBlock
from stitchsim.robot.stitch import interpolate_stitch, synthetic_stitch
from stitchsim.robot.trajectory import JointTrajectory, read_csv_rows

SETTINGS = IkSettings()


@pytest.fixture(
    scope="module",
    params=[(30.0, (0.0, 0.0)), (100.0, (0.0, 0.0)), (30.0, (3.0, -2.0))],
    ids=["block100x30", "block100x100", "block100x30-moving-centre"],
)
def solved(request: pytest.FixtureRequest) -> tuple[RobotScene, JointTrajectory]:
    height, shift = request.param
    scene = build_scene(TissueBlock(100.0, height, 40.0))
    stitch = synthetic_stitch(height, centre_shift_mm=shift)
    return scene, solve_stitch_ik(scene, stitch, SETTINGS)


def _forward(scene: RobotScene, q_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(scene.model)
    positions, rotations = [], []
    for q in q_rows:
        data.qpos[:] = scene.home_q
        data.qpos[scene.qpos_indices] = q
        mujoco.mj_kinematics(scene.model, data)
        positions.append(data.site_xpos[scene.needle_centre_site].copy())
        rotations.append(data.site_xmat[scene.needle_centre_site].reshape(3, 3).copy())
    return np.array(positions), rotations_to_quats(np.array(rotations))


def test_written_q_reproduce_needle_poses(
    solved: tuple[RobotScene, JointTrajectory], tmp_path: Path
) -> None:
    scene, trajectory = solved
    path = trajectory.write_json(tmp_path / "trajectory.json")
    written = json.loads(path.read_text())
    assert written["joint_names"] == list(scene.joint_names)
    waypoints = written["waypoints"]
    q = np.array([w["q"] for w in waypoints])
    stored_position = np.array([w["needle_centre_world_m"] for w in waypoints])
    stored_quat = np.array([w["needle_quat_world"] for w in waypoints])
    position, quat = _forward(scene, q)
    assert np.max(np.linalg.norm(position - stored_position, axis=1)) <= 1e-5
    assert np.max(rotation_angle_between(quat, stored_quat)) <= 1e-4
    # ... and the pose is the input centre and angle mapped through world_T_tissue.
    theta = np.array([w["theta_rad"] for w in waypoints])
    centre = np.array([w["centre_mm"] for w in waypoints])
    target_position, target_quat = scene.frame.needle_pose_to_world(centre, theta)
    assert np.max(np.linalg.norm(position - target_position, axis=1)) <= 1e-5
    assert np.max(rotation_angle_between(quat, target_quat)) <= 1e-4
    assert all(w["converged"] for w in waypoints)
    # tip angle read back from the site frame, in the tissue plane
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, quat[len(quat) // 2])
    x_tissue = scene.frame.world_R_tissue.T @ rotation.reshape(3, 3)[:, 0]
    assert np.arctan2(x_tissue[1], x_tissue[0]) == pytest.approx(theta[len(theta) // 2], abs=1e-4)


def test_stays_within_joint_ranges(solved: tuple[RobotScene, JointTrajectory]) -> None:
    scene, trajectory = solved
    low, high = scene.joint_range_rad.T
    assert np.all(trajectory.q >= low) and np.all(trajectory.q <= high)


def test_sub_waypoints_per_step(solved: tuple[RobotScene, JointTrajectory]) -> None:
    _, trajectory = solved
    steps = trajectory.step
    assert SETTINGS.waypoints_per_step >= 5
    assert len(trajectory) == round(steps[-1]) * SETTINGS.waypoints_per_step + 1
    np.testing.assert_allclose(np.diff(steps), 1.0 / SETTINGS.waypoints_per_step)
    # the tip moves at one nominal step (0.08 rad of arc) per step_time_s: the synthetic
    # stitch's steps of pi / 39 rad (> 0.08) take (pi / 39) / 0.08 step times each
    dtheta = np.abs(np.diff(trajectory.theta_rad))
    dt = np.diff(trajectory.time_s)
    assert np.all(dt >= 0.1 * trajectory.step_time_s / SETTINGS.waypoints_per_step - 1e-12)
    rate = dtheta / dt  # rad/s along the needle, where the turn sets the pace
    turning = dtheta > 0.5 * 0.08 / SETTINGS.waypoints_per_step
    np.testing.assert_allclose(rate[turning], 0.08 / trajectory.step_time_s, rtol=0.05)


def test_warm_start(solved: tuple[RobotScene, JointTrajectory]) -> None:
    _, trajectory = solved
    # From home the first waypoint needs many iterations; warm-started ones need few,
    # and consecutive solutions are close (same branch, no flips).
    assert trajectory.ik_iterations[0] > 10
    assert trajectory.ik_iterations[1:].max() <= 3
    assert np.abs(np.diff(trajectory.q, axis=0)).max() < 0.05


def test_deterministic() -> None:
    scene = build_scene(TissueBlock(100.0, 30.0, 40.0))
    stitch = synthetic_stitch(30.0, centre_shift_mm=(2.0, 1.0))
    first = solve_stitch_ik(scene, stitch, SETTINGS)
    second = solve_stitch_ik(build_scene(TissueBlock(100.0, 30.0, 40.0)), stitch, SETTINGS)
    np.testing.assert_array_equal(first.q, second.q)
    np.testing.assert_array_equal(first.ik_iterations, second.ik_iterations)
    np.testing.assert_array_equal(first.needle_centre_world_m, second.needle_centre_world_m)


def test_counter_clockwise_stitch() -> None:
    scene = build_scene(direction=1)
    stitch = synthetic_stitch(100.0, direction=1)
    assert stitch.theta_rad[0] == pytest.approx(np.pi)
    trajectory = solve_stitch_ik(scene, stitch, SETTINGS)
    assert trajectory.converged.all()
    with pytest.raises(ValueError, match="direction"):
        solve_stitch_ik(build_scene(), stitch, SETTINGS)


def test_csv_writer(solved: tuple[RobotScene, JointTrajectory], tmp_path: Path) -> None:
    scene, trajectory = solved
    path = trajectory.write_csv(tmp_path / "out" / "trajectory.csv")
    rows = read_csv_rows(path)
    assert len(rows) == len(trajectory)
    assert list(rows[0]) == trajectory.csv_header()
    assert float(rows[3][f"q_{scene.joint_names[6]}"]) == trajectory.q[3, 6]
    assert [p.name for p in path.parent.iterdir()] == ["trajectory.csv"]  # no temp file left


def test_interpolation_is_linear_between_steps() -> None:
    stitch = synthetic_stitch(30.0, centre_shift_mm=(4.0, 0.0))
    waypoints = interpolate_stitch(stitch, step_time_s=0.1, waypoints_per_step=5)
    assert len(waypoints) == stitch.n_steps * 5 + 1
    np.testing.assert_allclose(waypoints.theta_rad[::5], stitch.theta_rad)
    middle = 0.4 * stitch.theta_rad[1] + 0.6 * stitch.theta_rad[2]
    assert waypoints.theta_rad[5 + 3] == pytest.approx(middle)
    np.testing.assert_allclose(waypoints.centre_mm[::5], stitch.centre_mm)


SH_RADIUS_MM = 8.88
CT1_RADIUS_MM = 36.0 / np.pi


def test_stitch_timing_follows_the_needle_radius() -> None:
    # A pure turn takes one step_time_s per step_rad whatever the radius ...
    turn = {r: interpolate_stitch(synthetic_stitch(30.0, radius_mm=r), 0.1).time_s
            for r in (SH_RADIUS_MM, CT1_RADIUS_MM)}
    np.testing.assert_allclose(turn[SH_RADIUS_MM], turn[CT1_RADIUS_MM], rtol=0, atol=1e-12)
    # ... a centre motion is measured in steps of R * step_rad of travel: 60 mm over the 39
    # steps is 2.17 steps per step for SH (R 8.88 mm), 1.68 for CT-1 (R 11.46 mm).
    shift = (60.0, 0.0)
    moving = {r: interpolate_stitch(synthetic_stitch(30.0, centre_shift_mm=shift, radius_mm=r),
                                    0.1, waypoints_per_step=1).time_s
              for r in (SH_RADIUS_MM, CT1_RADIUS_MM)}
    steps = 39
    for radius, time_s in moving.items():
        per_step = np.hypot(*shift) / steps / (radius * 0.08)
        np.testing.assert_allclose(np.diff(time_s), 0.1 * per_step, rtol=1e-12)
    assert moving[SH_RADIUS_MM][-1] / moving[CT1_RADIUS_MM][-1] == pytest.approx(
        CT1_RADIUS_MM / SH_RADIUS_MM, rel=1e-12)
    # The default (and the scenario default) is the SH radius.
    default = interpolate_stitch(synthetic_stitch(30.0, centre_shift_mm=shift), 0.1, 1)
    np.testing.assert_array_equal(default.time_s, moving[SH_RADIUS_MM])


def test_stitch_from_result_takes_the_scenarios_needle() -> None:
    from types import SimpleNamespace

    from stitchsim.robot.stitch import stitch_from_result
    from stitchsim.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    scenario = load_scenario(root / "scenarios" / "block_3x10.toml").with_values(
        **{"needle.radius_mm": CT1_RADIUS_MM, "needle.step_rad": 0.1})
    centre = np.array([scenario.bite.centre_x_mm, scenario.tissue.height_mm])
    steps = [SimpleNamespace(theta_rad=-0.1 * k, centre_mm=centre) for k in range(1, 4)]
    result = SimpleNamespace(scenario=scenario, steps=steps,
                             track_reference_mm=[centre + [CT1_RADIUS_MM, 0.0]])
    stitch = stitch_from_result(result)
    assert stitch.radius_mm == CT1_RADIUS_MM and stitch.nominal_step_rad == 0.1


def test_stitch_radius_must_match_the_scene_needle() -> None:
    with pytest.raises(ValueError, match="radius"):
        solve_stitch_ik(build_scene(), synthetic_stitch(100.0, radius_mm=CT1_RADIUS_MM))


def test_trajectory_json_has_the_tip(solved: tuple[RobotScene, JointTrajectory]) -> None:
    scene, trajectory = solved
    waypoint = trajectory.to_dict()["waypoints"][7]
    tip = np.array(waypoint["needle_tip_world_m"])
    centre = np.array(waypoint["needle_centre_world_m"])
    assert np.linalg.norm(tip - centre) == pytest.approx(scene.needle_radius_m, abs=1e-12)
    expected_tip = scene.frame.points_to_world(np.array([
        trajectory.centre_mm[7]
        + SH_RADIUS_MM * np.array([np.cos(trajectory.theta_rad[7]),
                                   np.sin(trajectory.theta_rad[7])])]))[0]
    assert np.linalg.norm(tip - expected_tip) < 2e-5  # within the IK tolerance
