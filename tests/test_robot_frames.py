"""Tissue-plane mm <-> world m conversions."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from stitchsim.robot.frames import TissueFrame, canonical_quats, rotation_angle_between
from stitchsim.robot.scene import build_scene
from stitchsim.robot.scene_common import TissueBlock


@pytest.fixture(scope="module")
def scene_frame() -> TissueFrame:
    return build_scene(TissueBlock(100.0, 30.0, 40.0)).frame


@pytest.fixture()
def tilted_frame() -> TissueFrame:
    """A frame with a generic rotation and offset, so no axis coincidence hides a bug."""
    quat = np.array([0.9, 0.2, -0.3, 0.25])
    return TissueFrame.from_pose([0.3, -0.2, 0.8], quat / np.linalg.norm(quat), 100, 30, 40)


def test_scene_axes_are_documented_choice(scene_frame: TissueFrame) -> None:
    rotation = scene_frame.world_R_tissue
    np.testing.assert_allclose(rotation[:, 0], [1, 0, 0], atol=1e-12)  # x_t = world +x
    np.testing.assert_allclose(rotation[:, 1], [0, 0, 1], atol=1e-12)  # y_t = world +z (up)
    np.testing.assert_allclose(rotation[:, 2], [0, -1, 0], atol=1e-12)  # n_t = world -y
    np.testing.assert_allclose(scene_frame.normal_world, np.cross(rotation[:, 0], rotation[:, 1]))


def test_frame_is_read_from_tissue_origin_site() -> None:
    scene = build_scene(TissueBlock(80.0, 50.0, 30.0))
    data = mujoco.MjData(scene.model)
    mujoco.mj_kinematics(scene.model, data)
    site = scene.model.site("tissue_origin").id
    np.testing.assert_allclose(scene.frame.origin_world_m, data.site_xpos[site])
    # the origin is the bottom corner of the cross-section at the free edge: on the table top
    table = scene.model.geom("table").id
    table_top = data.geom_xpos[table][2] + scene.model.geom_size[table][1]
    assert scene.frame.origin_world_m[2] == pytest.approx(table_top)


def test_points_round_trip(tilted_frame: TissueFrame) -> None:
    rng = np.random.default_rng(3)
    points_mm = rng.uniform(-50, 150, size=(20, 2))
    world = tilted_frame.points_to_world(points_mm)
    assert world.shape == (20, 3)
    np.testing.assert_allclose(tilted_frame.world_to_points(world), points_mm, atol=1e-9)
    np.testing.assert_allclose(tilted_frame.world_to_normal_offset_mm(world), 0.0, atol=1e-9)
    # mm -> m: distances scale by 1e-3
    assert np.linalg.norm(world[1] - world[0]) == pytest.approx(
        1e-3 * np.linalg.norm(points_mm[1] - points_mm[0])
    )


def test_points3_and_projection(tilted_frame: TissueFrame) -> None:
    points = np.array([[10.0, 20.0, 7.0], [0.0, 0.0, -3.0]])
    world = tilted_frame.points3_to_world(points)
    np.testing.assert_allclose(tilted_frame.world_to_points(world), points[:, :2], atol=1e-9)
    np.testing.assert_allclose(tilted_frame.world_to_normal_offset_mm(world), points[:, 2])


def test_needle_pose_axes(tilted_frame: TissueFrame) -> None:
    centre = np.array([25.0, 30.0])
    for theta in (0.0, -1.0, -math.pi, 2.5):
        position, quat = tilted_frame.needle_pose_to_world(centre, theta)
        np.testing.assert_allclose(position, tilted_frame.points_to_world(centre[None])[0])
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, quat)
        rotation = rotation.reshape(3, 3)
        tip_mm = centre + 8.88 * np.array([math.cos(theta), math.sin(theta)])
        tip_world = tilted_frame.points_to_world(tip_mm[None])[0]
        np.testing.assert_allclose(position + 8.88e-3 * rotation[:, 0], tip_world, atol=1e-12)
        np.testing.assert_allclose(rotation[:, 2], tilted_frame.normal_world, atol=1e-12)
        assert quat[0] >= 0.0


def test_needle_pose_vectorised_matches_single(tilted_frame: TissueFrame) -> None:
    centres = np.array([[25.0, 30.0], [26.0, 29.0], [27.0, 28.0]])
    thetas = np.array([0.0, -0.5, -1.0])
    positions, quats = tilted_frame.needle_pose_to_world(centres, thetas)
    for i in range(3):
        p, q = tilted_frame.needle_pose_to_world(centres[i], thetas[i])
        np.testing.assert_allclose(positions[i], p)
        np.testing.assert_allclose(quats[i], q)


def test_forces_and_moments(tilted_frame: TissueFrame) -> None:
    forces = np.array([[1.0, 0.0], [0.0, -2.0], [0.3, 0.4]])
    world = tilted_frame.forces_to_world(forces)
    np.testing.assert_allclose(np.linalg.norm(world, axis=1), np.linalg.norm(forces, axis=1))
    np.testing.assert_allclose(world[0], tilted_frame.world_R_tissue[:, 0])
    np.testing.assert_allclose(world @ tilted_frame.normal_world, 0.0, atol=1e-12)
    moments = tilted_frame.moments_to_world(np.array([1000.0, -2.0]))  # N mm -> N m
    np.testing.assert_allclose(moments[0], tilted_frame.normal_world)
    np.testing.assert_allclose(moments[1], -2e-3 * tilted_frame.normal_world)


def test_body_pose_to_world(tilted_frame: TissueFrame) -> None:
    position, quat = tilted_frame.body_pose_to_world([10.0, 0.0, -5.0], np.eye(3))
    np.testing.assert_allclose(
        position, tilted_frame.points3_to_world(np.array([[10.0, 0.0, -5.0]]))[0]
    )
    angle = rotation_angle_between(
        quat, canonical_quats(tilted_frame.needle_pose_to_world([0.0, 0.0], 0.0)[1])
    )
    assert angle < 1e-12


def test_rejects_non_rotation() -> None:
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="orthonormal"):
        TissueFrame(bad, 1.0, 1.0, 1.0)
