"""Tissue-plane millimetres <-> world metres: the only place where that conversion happens.

The 2D tissue model lives in the tissue plane, in millimetres, with x_t across the block
(the clamped edge is x = W), y_t up (the top surface is y = H) and the origin at the bottom
corner of the cross-section at the free edge, at mid-depth. The tissue-plane normal
n_t = x_t x y_t runs along the block depth. In the scene (``models/scene.xml``) these axes are

    x_t = world +x,    y_t = world +z (up),    n_t = world -y,

and the pose ``world_T_tissue`` of that frame is read from the scene's ``tissue_origin``
site, so the maps below work for any placement of the site.

Needle pose convention (site ``needle_centre``): origin at the needle centre, z axis = the
needle's rotation axis = n_t, x axis from the centre toward the tip, y = z x x. A needle whose
tip is at polar angle theta (radians, counter-clockwise from +x_t about n_t) therefore has the
orientation ``world_R_tissue @ Rot_z(theta)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

MM_TO_M = 1e-3
"""Metres per millimetre."""

TISSUE_ORIGIN_SITE = "tissue_origin"


@dataclass(frozen=True)
class TissueFrame:
    """Pose of the tissue frame in the world and the block size.

    Attributes:
        world_T_tissue: (4, 4) homogeneous transform, metres: a point p_t (metres, tissue
            axes) maps to ``world_T_tissue @ [p_t, 1]``. Columns 0, 1, 2 of the rotation
            block are x_t, y_t, n_t in world coordinates.
        width_mm: block width W along x_t (mm).
        height_mm: block height H along y_t (mm).
        thickness_mm: block depth along n_t (mm); the tissue plane is its mid-plane.
    """

    world_T_tissue: NDArray[np.float64]
    width_mm: float
    height_mm: float
    thickness_mm: float

    def __post_init__(self) -> None:
        transform = np.array(self.world_T_tissue, dtype=float)
        if transform.shape != (4, 4):
            raise ValueError(f"world_T_tissue must be 4x4, got {transform.shape}")
        rotation = transform[:3, :3]
        if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-9):
            raise ValueError("world_T_tissue rotation block is not orthonormal")
        transform.setflags(write=False)
        object.__setattr__(self, "world_T_tissue", transform)

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        width_mm: float,
        height_mm: float,
        thickness_mm: float,
    ) -> TissueFrame:
        """Read ``world_T_tissue`` from the ``tissue_origin`` site (kinematics must be current).

        Args:
            model: the compiled model with a ``tissue_origin`` site.
            data: its data, after ``mj_kinematics`` (or a forward pass).
            width_mm: block width W along x_t, mm.
            height_mm: block height H along y_t, mm.
            thickness_mm: block depth along n_t, mm.

        Returns:
            The ``TissueFrame``.
        """
        site_id = model.site(TISSUE_ORIGIN_SITE).id
        transform = np.eye(4)
        transform[:3, :3] = data.site_xmat[site_id].reshape(3, 3)
        transform[:3, 3] = data.site_xpos[site_id]
        return cls(transform, float(width_mm), float(height_mm), float(thickness_mm))

    @classmethod
    def from_pose(
        cls,
        position_m: ArrayLike,
        quat_wxyz: ArrayLike,
        width_mm: float,
        height_mm: float,
        thickness_mm: float,
    ) -> TissueFrame:
        """Build from the tissue frame's world position (m) and quaternion (w, x, y, z).

        Args:
            position_m: (3,) float, the tissue origin, world frame, m.
            quat_wxyz: (4,) w x y z, the tissue frame's orientation in the world (normalised
                here).
            width_mm: block width W along x_t, mm.
            height_mm: block height H along y_t, mm.
            thickness_mm: block depth along n_t, mm.

        Returns:
            The ``TissueFrame``.
        """
        rotation = np.empty(9)
        quat = np.asarray(quat_wxyz, dtype=float)
        mujoco.mju_quat2Mat(rotation, quat / np.linalg.norm(quat))
        transform = np.eye(4)
        transform[:3, :3] = rotation.reshape(3, 3)
        transform[:3, 3] = np.asarray(position_m, dtype=float)
        return cls(transform, float(width_mm), float(height_mm), float(thickness_mm))

    @property
    def world_R_tissue(self) -> NDArray[np.float64]:
        """(3, 3) rotation: columns x_t, y_t, n_t in world coordinates."""
        return self.world_T_tissue[:3, :3]

    @property
    def origin_world_m(self) -> NDArray[np.float64]:
        """(3,) world position of the tissue origin, metres."""
        return self.world_T_tissue[:3, 3]

    @property
    def normal_world(self) -> NDArray[np.float64]:
        """(3,) unit tissue-plane normal n_t = x_t x y_t in world coordinates."""
        return self.world_T_tissue[:3, 2]

    def offsets_to_world(self, offsets_mm: ArrayLike) -> NDArray[np.float64]:
        """Vectors (n, 3) in tissue axes (x_t, y_t, n_t), mm -> world vectors (n, 3), m.

        v_w = world_R_tissue @ v_t * 1e-3 (a free vector: no translation).

        Args:
            offsets_mm: (n, 3) or (3,) float, tissue axes (x_t, y_t, n_t), mm.

        Returns:
            (n, 3) float, world frame, m.
        """
        offsets = np.atleast_2d(np.asarray(offsets_mm, dtype=float))
        return offsets @ self.world_R_tissue.T * MM_TO_M

    def points3_to_world(self, points_mm: ArrayLike) -> NDArray[np.float64]:
        """Points (n, 3) in tissue coordinates (x_t, y_t, n_t), mm -> world (n, 3), m.

        Args:
            points_mm: (n, 3) or (3,) float, tissue coordinates (x_t, y_t, n_t), mm.

        Returns:
            (n, 3) float, world frame, m.
        """
        return self.origin_world_m + self.offsets_to_world(points_mm)

    def points_to_world(self, points_mm: ArrayLike) -> NDArray[np.float64]:
        """Tissue-plane points (n, 2) mm -> world points (n, 3) m, on the mid-depth plane.

        p_w = o + world_R_tissue @ (x, y, 0) * 1e-3, with o the tissue origin in the world.

        Args:
            points_mm: (n, 2) or (2,) float, tissue plane, mm.

        Returns:
            (n, 3) float, world frame, m.

        Raises:
            ValueError: the points are not 2-D.
        """
        points = np.atleast_2d(np.asarray(points_mm, dtype=float))
        if points.shape[-1] != 2:
            raise ValueError(f"tissue-plane points must have shape (n, 2), got {points.shape}")
        planar = np.concatenate([points, np.zeros((points.shape[0], 1))], axis=1)
        return self.points3_to_world(planar)

    def world_to_points(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """World points (n, 3) m -> tissue-plane points (n, 2) mm (inverse of points_to_world).

        p_t = world_R_tissue^T (p_w - o) * 1e3; the out-of-plane (n_t) component is dropped,
        i.e. the point is projected orthogonally onto the tissue plane.

        Args:
            points_m: (n, 3) or (3,) float, world frame, m.

        Returns:
            (n, 2) float, tissue plane, mm.
        """
        points = np.atleast_2d(np.asarray(points_m, dtype=float))
        local = (points - self.origin_world_m) @ self.world_R_tissue / MM_TO_M
        return local[:, :2]

    def world_to_normal_offset_mm(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """World points (n, 3) m -> signed distance (n,) from the tissue plane along n_t, mm.

        Args:
            points_m: (n, 3) or (3,) float, world frame, m.

        Returns:
            (n,) float, along n_t from the mid-depth plane, mm.
        """
        points = np.atleast_2d(np.asarray(points_m, dtype=float))
        return (points - self.origin_world_m) @ self.normal_world / MM_TO_M

    def needle_rotations_world(self, theta_rad: ArrayLike) -> NDArray[np.float64]:
        """Tip angles (n,) rad -> world rotation matrices (n, 3, 3) of the needle_centre frame.

        R = world_R_tissue @ Rot_z(theta): x axis toward the tip, z axis = n_t.

        Args:
            theta_rad: (n,) or scalar float, tip angle, CCW from +x_t about n_t, rad.

        Returns:
            (n, 3, 3) float, the needle_centre frame's axes as columns, world frame.
        """
        theta = np.atleast_1d(np.asarray(theta_rad, dtype=float))
        cos, sin = np.cos(theta), np.sin(theta)
        tissue_R_needle = np.zeros((theta.size, 3, 3))
        tissue_R_needle[:, 0, 0] = cos
        tissue_R_needle[:, 0, 1] = -sin
        tissue_R_needle[:, 1, 0] = sin
        tissue_R_needle[:, 1, 1] = cos
        tissue_R_needle[:, 2, 2] = 1.0
        return np.einsum("ij,njk->nik", self.world_R_tissue, tissue_R_needle)

    def needle_pose_to_world(
        self, centre_mm: ArrayLike, theta_rad: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Needle centre (2,) or (n, 2) mm and tip angle () or (n,) rad -> world pose.

        Args:
            centre_mm: (2,) or (n, 2) float, the needle centre, tissue plane, mm.
            theta_rad: () or (n,) float, the tip angle, CCW from +x_t about n_t, rad.

        Returns:
            The position (3,) or (n, 3), world frame, metres, and the unit quaternion (4,) or
            (n, 4), (w, x, y, z) in MuJoCo's convention with w >= 0, of the
            ``needle_centre`` site frame.

        Raises:
            ValueError: the numbers of centres and angles differ.
        """
        centre = np.asarray(centre_mm, dtype=float)
        single = centre.ndim == 1
        positions = self.points_to_world(np.atleast_2d(centre))
        rotations = self.needle_rotations_world(theta_rad)
        if rotations.shape[0] != positions.shape[0]:
            raise ValueError(f"{positions.shape[0]} needle centres but {rotations.shape[0]} angles")
        quats = rotations_to_quats(rotations)
        if single:
            return positions[0], quats[0]
        return positions, quats

    def body_pose_to_world(
        self, position_mm: ArrayLike, tissue_R_body: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pose of a body given in tissue coordinates -> world position (3,) m, quat (4,).

        world_R_body = world_R_tissue @ tissue_R_body.

        Args:
            position_mm: (3,) float, origin of the body in (x_t, y_t, n_t), mm.
            tissue_R_body: (3, 3) float, its axes as columns in tissue axes.

        Returns:
            (position (3,) float, world frame, m; quaternion (4,) w x y z, w >= 0).
        """
        position = self.points3_to_world(np.asarray(position_mm, dtype=float).reshape(1, 3))[0]
        rotation = self.world_R_tissue @ np.asarray(tissue_R_body, dtype=float)
        return position, rotations_to_quats(rotation[None])[0]

    def forces_to_world(self, forces_n: ArrayLike) -> NDArray[np.float64]:
        """Tissue-plane forces (n, 2) N -> world forces (n, 3) N (no unit change).

        Args:
            forces_n: (n, 2) or (2,) float, tissue plane (x_t, y_t), N.

        Returns:
            (n, 3) float, world frame, N.

        Raises:
            ValueError: the forces are not 2-D.
        """
        forces = np.atleast_2d(np.asarray(forces_n, dtype=float))
        if forces.shape[-1] != 2:
            raise ValueError(f"tissue-plane forces must have shape (n, 2), got {forces.shape}")
        return forces @ self.world_R_tissue[:, :2].T

    def moments_to_world(self, moments_nmm: ArrayLike) -> NDArray[np.float64]:
        """In-plane moments (n,) N mm about n_t -> world moment vectors (n, 3) N m.

        M_w = M * 1e-3 * n_t: a planar moment is a vector along the plane normal.

        Args:
            moments_nmm: (n,) or scalar float, about n_t, N mm.

        Returns:
            (n, 3) float, world frame, N m.
        """
        moments = np.atleast_1d(np.asarray(moments_nmm, dtype=float))
        return moments[:, None] * MM_TO_M * self.normal_world


def rotations_to_quats(rotations: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices (n, 3, 3) -> unit quaternions (n, 4), (w, x, y, z), w >= 0.

    Args:
        rotations: (n, 3, 3) float, rotation matrices.

    Returns:
        (n, 4) float, w x y z, w >= 0.
    """
    quats = np.empty((rotations.shape[0], 4))
    for index, rotation in enumerate(rotations):
        mujoco.mju_mat2Quat(quats[index], np.ascontiguousarray(rotation).ravel())
    return canonical_quats(quats)


def canonical_quats(quats: ArrayLike) -> NDArray[np.float64]:
    """Normalise quaternions (..., 4) and flip their sign so that w >= 0.

    Args:
        quats: (..., 4) float, w x y z.

    Returns:
        (..., 4) float, unit, w x y z, w >= 0.
    """
    q = np.asarray(quats, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def rotation_angle_between(quats_a: ArrayLike, quats_b: ArrayLike) -> NDArray[np.float64]:
    """Angle (rad) of the relative rotation between unit quaternions (..., 4), sign-invariant.

    angle = 2 acos(|<a, b>|), computed as 2 atan2(|a^-1 b|_vec, |<a, b>|) for accuracy
    near zero.

    Args:
        quats_a: (..., 4) float, unit, w x y z.
        quats_b: (..., 4) float, unit, w x y z (broadcast against ``quats_a``).

    Returns:
        (...,) float, in [0, pi], rad.
    """
    a = np.asarray(quats_a, dtype=float)
    b = np.asarray(quats_b, dtype=float)
    dot = np.abs(np.sum(a * b, axis=-1))
    # |vector part of a* b| = sqrt(1 - dot^2) for unit quaternions; use the cross terms.
    w_a, v_a = a[..., :1], a[..., 1:]
    w_b, v_b = b[..., :1], b[..., 1:]
    vec = w_a * v_b - w_b * v_a - np.cross(v_a, v_b)
    return 2.0 * np.arctan2(np.linalg.norm(vec, axis=-1), dot)
