"""Dynamic replay: tracking under gravity and the tissue's load, torque bookkeeping."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from stitchsim.robot.feasibility import joint_velocities
from stitchsim.robot.ik import solve_stitch_ik
from stitchsim.robot.replay import (
    PANDA_ACCELERATION_LIMIT_RAD_S2,
    PANDA_JERK_LIMIT_RAD_S3,
    blend_time,
    blended_reference,
    reference_peaks,
    replay_trajectory,
    robot_rate_limits,
    segment_velocities,
)
from stitchsim.robot.scene import RobotScene, build_scene
from stitchsim.robot.scene_common import TissueBlock
from stitchsim.robot.stitch import Stitch, synthetic_stitch
from stitchsim.robot.trajectory import JointTrajectory


@pytest.fixture(scope="module")
def planned() -> tuple[RobotScene, Stitch, JointTrajectory]:
    scene = build_scene(TissueBlock(100.0, 100.0, 40.0))
    stitch = synthetic_stitch(100.0)
    return scene, stitch, solve_stitch_ik(scene, stitch)


def test_tracks_the_plan_within_limits(planned: tuple[RobotScene, Stitch, JointTrajectory]) -> None:
    scene, stitch, trajectory = planned
    result = replay_trajectory(scene, trajectory, synthetic_stitch(100.0, with_loads=True))
    assert result.tracking_error_mm.max() < 0.5
    assert result.orientation_error_rad.max() < 0.01
    assert result.torque_ratio.max() < 1.0 and not result.saturated
    assert result.n_steps == pytest.approx(
        (trajectory.time_s[-1] + 2 * result.blend_time_s) / 1e-3, abs=1
    )
    # gravity is carried by the motors: the shoulder works even at rest
    assert abs(result.torque_at_waypoint_nm[0, 1]) > 5.0


def test_tissue_load_is_resisted_by_jacobian_transpose(
    planned: tuple[RobotScene, Stitch, JointTrajectory],
) -> None:
    scene, stitch, trajectory = planned
    count = stitch.theta_rad.size
    force_planar = np.array([1.5, -2.0])  # N, tissue plane
    moment_nmm = 5.0
    loaded = Stitch(
        stitch.theta_rad,
        stitch.centre_mm,
        np.tile(force_planar, (count, 1)),
        np.full(count, moment_nmm),
    )
    free = replay_trajectory(scene, trajectory, stitch)
    pushed = replay_trajectory(scene, trajectory, loaded)
    index = len(trajectory) // 2
    model = scene.model
    data = mujoco.MjData(model)
    data.qpos[scene.qpos_indices] = trajectory.q[index]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    jac_p = np.empty((3, model.nv))
    jac_r = np.empty((3, model.nv))
    mujoco.mj_jacSite(model, data, jac_p, jac_r, scene.needle_centre_site)
    force_world = scene.frame.forces_to_world(force_planar[None])[0]
    moment_world = scene.frame.moments_to_world(np.array([moment_nmm]))[0]
    expected = -(jac_p.T @ force_world + jac_r.T @ moment_world)[scene.dof_indices]
    measured = pushed.torque_at_waypoint_nm[index] - free.torque_at_waypoint_nm[index]
    np.testing.assert_allclose(measured, expected, rtol=0.03, atol=0.01)
    assert np.abs(expected).max() > 0.5  # the load is not negligible


def test_blended_reference_is_c2_at_rest_and_no_faster_than_the_waypoints() -> None:
    tau = np.array([0.0, 0.3, 0.5, 0.52, 0.9, 1.4])  # uneven, one short segment
    q = np.array([[0.0, 1.0], [0.3, 0.9], [0.5, 0.9], [0.51, 0.95], [0.4, 1.2], [0.6, 1.2]])
    h = 0.05
    dt = 1e-5
    t = np.arange(0.0, tau[-1] + 2 * h + dt / 2, dt)
    ref = blended_reference(tau, q, h, t)
    # consistent derivatives, no jump in position, velocity or acceleration
    inner = slice(1, -1)  # np.gradient is one-sided at the ends
    np.testing.assert_allclose(np.gradient(ref.q, t, axis=0)[inner], ref.qdot[inner], atol=1e-6)
    # (the jerk jumps at the kernel's peak: a central difference is off by ~ jump dt / 2)
    np.testing.assert_allclose(np.gradient(ref.qdot, t, axis=0)[inner], ref.qddot[inner],
                               atol=0.05)
    v = segment_velocities(tau, q)
    dv = np.diff(v, axis=0)
    # bounded jerk: |jerk| <= sum |dv_m| / h^2, so the acceleration moves by at most that dt
    jerk_bound = np.abs(dv).sum(axis=0) / h**2
    assert np.all(np.abs(ref.jerk).max(axis=0) <= jerk_bound * (1 + 1e-12))
    assert np.all(np.abs(np.diff(ref.qddot, axis=0)).max(axis=0) <= jerk_bound * dt * 1.01)
    # rest at both ends, on the first and last waypoint
    np.testing.assert_allclose(ref.q[0], q[0], atol=1e-15)
    np.testing.assert_allclose(ref.q[-1], q[-1], atol=1e-12)
    np.testing.assert_allclose(ref.qdot[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref.qddot[[0, -1]], 0.0, atol=1e-9)
    # never faster than the fastest waypoint-to-waypoint speed (the velocity check's)
    assert np.all(np.abs(ref.qdot).max(axis=0) <= np.abs(v).max(axis=0) + 1e-12)
    # an isolated corner (waypoint 1, 0.2 s from its neighbours): passed at dv h / 6
    at_1 = blended_reference(tau, q, h, np.array([tau[1] + h]))
    np.testing.assert_allclose(at_1.q[0] - q[1], dv[1] * h / 6, atol=1e-12)
    np.testing.assert_allclose(
        blended_reference(tau, q, h, np.array([tau[1] + 2 * h])).q[0],
        q[1] + v[2] * h, atol=1e-12)  # back on the segment after h
    with pytest.raises(ValueError):
        blended_reference(tau, q, 0.0, t)


def test_blend_time_keeps_the_reference_within_the_acceleration_and_jerk_limits(
    planned: tuple[RobotScene, Stitch, JointTrajectory],
) -> None:
    _, _, trajectory = planned
    assert blend_time(trajectory, None, jerk_limit=None) == pytest.approx(
        0.5 * trajectory.step_time_s)
    assert blend_time(trajectory, None, 0.02, None) == pytest.approx(0.02)
    limit = np.asarray(PANDA_ACCELERATION_LIMIT_RAD_S2) / 100.0
    dv = np.abs(np.diff(segment_velocities(trajectory.time_s, trajectory.q), axis=0))
    h = blend_time(trajectory, tuple(limit))
    assert h >= float(np.max(dv / limit)) > 0.5 * trajectory.step_time_s
    peak, _ = reference_peaks(trajectory.time_s, trajectory.q, h)
    assert np.all(peak <= limit * (1 + 1e-6))
    with pytest.raises(ValueError):
        blend_time(trajectory, (1.0, 2.0))


def test_the_panda_gets_libfrankas_rate_limits_another_arm_none(
    planned: tuple[RobotScene, Stitch, JointTrajectory],
) -> None:
    scene = planned[0]
    assert robot_rate_limits(scene) == (PANDA_ACCELERATION_LIMIT_RAD_S2, PANDA_JERK_LIMIT_RAD_S3)
    other = dataclasses.replace(scene, joint_names=tuple(f"psm_{k}" for k in range(7)))
    assert robot_rate_limits(other) == (None, None)


def test_nearby_velocity_changes_add_up_and_the_blend_widens() -> None:
    """Speed 0.5, 1.0 (for 10 ms), 1.5, 1.0, 0.5 rad/s: every change is 0.5 rad/s and alone
    asks 0.5 / h, but the two 10 ms apart ask nearly 1 / h together; blend_time widens h
    until the exact peak (reference_peaks, checked against a dense sampling) is at the
    limit, and no further."""
    tau = np.array([0.0, 0.5, 0.51, 1.01, 1.51, 2.01])
    speed = np.array([0.5, 1.0, 1.5, 1.0, 0.5])
    q = np.concatenate([[0.0], np.cumsum(speed * np.diff(tau))])[:, None]
    count = tau.size
    trajectory = JointTrajectory(
        ("j",), 0.1, np.arange(float(count)), tau, np.zeros(count), np.zeros((count, 2)), q,
        np.zeros((count, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (count, 1)),
        np.zeros(count, dtype=np.int64), np.zeros(count), np.zeros(count),
        np.ones(count, dtype=bool))
    single = 0.5 / 20.0
    h = blend_time(trajectory, (20.0,), 0.0, None)
    assert h > 1.5 * single
    peak, peak_jerk = reference_peaks(tau, q, h)
    dense = blended_reference(tau, q, h, np.linspace(0.0, tau[-1] + 2 * h, 400001))
    np.testing.assert_allclose(peak, np.abs(dense.qddot).max(axis=0), rtol=1e-4)
    np.testing.assert_allclose(peak_jerk, np.abs(dense.jerk).max(axis=0), rtol=1e-9)
    assert 20.0 * (1 - 1e-3) < peak[0] <= 20.0 * (1 + 1e-6)
    h_jerk = blend_time(trajectory, None, 0.0, (50.0,))
    assert reference_peaks(tau, q, h_jerk)[1][0] <= 50.0 * (1 + 1e-6)


def _speed_step(trajectory: JointTrajectory, factor: float) -> JointTrajectory:
    """The same waypoints, the second half ``factor`` times faster (a velocity step)."""
    durations = np.diff(trajectory.time_s)
    durations[len(durations) // 2:] /= factor
    return dataclasses.replace(trajectory, time_s=np.concatenate([[0.0], np.cumsum(durations)]))


def test_a_velocity_step_does_not_spike_the_torque(
    planned: tuple[RobotScene, Stitch, JointTrajectory],
) -> None:
    """The waypoint-to-waypoint speed doubles at mid-stitch (still 0.6 of the joints' speed
    limits): the reference blends it within the acceleration limits, and the servo's torque
    stays where it is at constant speed (a C1 interpolation through the waypoints asked 3.5
    times joint7's limit there)."""
    scene, _, trajectory = planned
    loads = synthetic_stitch(100.0, with_loads=True)
    steady = replay_trajectory(scene, trajectory, loads)
    stepped_trajectory = _speed_step(trajectory, 2.0)
    speed = np.abs(joint_velocities(stepped_trajectory.q, stepped_trajectory.time_s))
    assert 0.5 < (speed / scene.velocity_limit_rad_s).max() < 1.0
    stepped = replay_trajectory(scene, stepped_trajectory, loads)
    middle = len(trajectory) // 2
    window = slice(middle - 3, middle + 4)
    assert stepped.torque_ratio[window].max() < 1.1 * steady.torque_ratio[window].max()
    assert stepped.torque_ratio.max() < 0.6 and not stepped.saturated
    limit = np.asarray(PANDA_ACCELERATION_LIMIT_RAD_S2)
    assert np.all(stepped.max_reference_acceleration <= limit * (1 + 1e-9))
    assert stepped.tracking_error_mm.max() < 0.5


def test_the_load_follows_the_planned_step_on_an_uneven_timing(
    planned: tuple[RobotScene, Stitch, JointTrajectory],
) -> None:
    """The tissue load of insertion step s is applied when the reference is at step s, also
    when the steps do not take equal time."""
    scene, stitch, trajectory = planned
    uneven = _speed_step(trajectory, 2.0)
    count = stitch.theta_rad.size
    ramp = np.linspace(0.0, 1.0, count)  # load grows with the step
    loaded = Stitch(stitch.theta_rad, stitch.centre_mm,
                    np.column_stack([3.0 * ramp, np.zeros(count)]), np.zeros(count))
    free = replay_trajectory(scene, uneven, stitch)
    pushed = replay_trajectory(scene, uneven, loaded)
    model = scene.model
    data = mujoco.MjData(model)
    jac_p = np.empty((3, model.nv))
    jac_r = np.empty((3, model.nv))
    for index in (len(trajectory) // 4, 3 * len(trajectory) // 4):
        data.qpos[scene.qpos_indices] = uneven.q[index]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jac_p, jac_r, scene.needle_centre_site)
        force = np.interp(uneven.step[index], np.arange(count), 3.0 * ramp)
        force_world = scene.frame.forces_to_world(np.array([[force, 0.0]]))[0]
        expected = -(jac_p.T @ force_world)[scene.dof_indices]
        measured = pushed.torque_at_waypoint_nm[index] - free.torque_at_waypoint_nm[index]
        np.testing.assert_allclose(measured, expected, rtol=0.05, atol=0.02)
