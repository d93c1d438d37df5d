"""A model camera's view and projection: which pixel shows a world point.

MuJoCo cameras look along their frame's -z axis with +y up and +x to the right
(``data.cam_xpos``, ``data.cam_xmat``), with a vertical field of view ``model.cam_fovy``
(degrees); the horizontal extent follows from the image's aspect ratio. With the focal
length f = (H / 2) / tan(fovy / 2) pixels, a point at camera coordinates (x, y, z) (z < 0
in front) lands at

    column = W / 2 + f x / (-z),    row = H / 2 - f y / (-z)

(pixel units from the top-left corner of the image, as numpy indexes a frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class CameraView:
    """Pose (world, m) and field of view of a camera for an image of width x height px.

    Attributes:
        position_m: (3,) camera position, world frame, m.
        rotation: (3, 3) columns = camera x (right), y (up), z (backward) in world axes.
        fovy_deg: vertical field of view, degrees.
        width: image width, pixels.
        height: image height, pixels.
    """

    position_m: NDArray[np.float64]
    rotation: NDArray[np.float64]
    fovy_deg: float
    width: int
    height: int

    @classmethod
    def from_model(cls, model: mujoco.MjModel, data: mujoco.MjData, camera: str | int,
                   width: int, height: int) -> CameraView:
        """Read a fixed camera from a model and its (current) kinematics.

        Args:
            model: the compiled model.
            data: its data, with current kinematics (``cam_xpos``, ``cam_xmat``).
            camera: the camera's name or id.
            width: image width, pixels.
            height: image height, pixels.

        Returns:
            The ``CameraView``.
        """
        cam_id = model.camera(camera).id
        return cls(data.cam_xpos[cam_id].copy(), data.cam_xmat[cam_id].reshape(3, 3).copy(),
                   float(model.cam_fovy[cam_id]), int(width), int(height))

    @property
    def focal_px(self) -> float:
        """Focal length in pixels, (H / 2) / tan(fovy / 2)."""
        return 0.5 * self.height / math.tan(math.radians(self.fovy_deg) / 2.0)

    def view_matrix(self) -> NDArray[np.float64]:
        """(4, 4) world -> camera transform (OpenGL eye coordinates, m)."""
        view = np.eye(4)
        view[:3, :3] = self.rotation.T
        view[:3, 3] = -self.rotation.T @ self.position_m
        return view

    def projection_matrix(self, znear_m: float, zfar_m: float) -> NDArray[np.float64]:
        """(4, 4) OpenGL perspective projection (eye -> clip coordinates).

        Args:
            znear_m: the near clipping distance, m.
            zfar_m: the far clipping distance, m.

        Returns:
            (4, 4) float.
        """
        top = znear_m * math.tan(math.radians(self.fovy_deg) / 2.0)
        right = top * self.width / self.height
        proj = np.zeros((4, 4))
        proj[0, 0] = znear_m / right
        proj[1, 1] = znear_m / top
        proj[2, 2] = -(zfar_m + znear_m) / (zfar_m - znear_m)
        proj[2, 3] = -2.0 * zfar_m * znear_m / (zfar_m - znear_m)
        proj[3, 2] = -1.0
        return proj

    def project(self, points_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World points (n, 3) m -> (pixels (n, 2) as (column, row), depth (n,) m in front).

        Uses view_matrix and projection_matrix (any near/far: they cancel in x and y).

        Args:
            points_m: (n, 3) or (3,) float, world frame, m.

        Returns:
            (pixels (n, 2) float, (column, row) from the image's top-left corner; depth (n,)
            float, m, positive in front of the camera).
        """
        points = np.atleast_2d(np.asarray(points_m, dtype=float))
        homogeneous = np.column_stack([points, np.ones(len(points))])
        eye = homogeneous @ self.view_matrix().T
        clip = eye @ self.projection_matrix(0.01, 100.0).T
        ndc = clip[:, :2] / clip[:, 3:4]
        pixels = np.column_stack([(ndc[:, 0] + 1.0) * 0.5 * self.width,
                                  (1.0 - ndc[:, 1]) * 0.5 * self.height])
        return pixels, -eye[:, 2]
