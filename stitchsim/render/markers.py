"""Decorations drawn as MuJoCo user geoms (mjv_initGeom / mjv_connector) after mjv_updateScene.

Sizes are in metres (world), positions come from ``stitchsim.robot.frames.TissueFrame``.
When the scene's geom buffer is full the rest is skipped (MuJoCo's own behaviour for
model geoms as well).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

_IDENTITY = np.eye(3).ravel()


def _next_geom(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    scene.ngeom += 1
    return geom


def add_sphere(scene: mujoco.MjvScene, position_m: ArrayLike, radius_m: float,
               rgba: ArrayLike) -> None:
    """A sphere of radius_m at position_m (3,).

    Args:
        scene: the MjvScene (nothing is added when its geom buffer is full).
        position_m: (3,) float, world frame, m.
        radius_m: m.
        rgba: (4,) float, RGBA in [0, 1].
    """
    geom = _next_geom(scene)
    if geom is None:
        return
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius_m, 0.0, 0.0]),
                        np.asarray(position_m, dtype=float), _IDENTITY,
                        np.asarray(rgba, dtype=np.float32))


def add_segment(scene: mujoco.MjvScene, start_m: ArrayLike, end_m: ArrayLike, radius_m: float,
                rgba: ArrayLike) -> None:
    """A capsule of radius_m from start_m to end_m (3,).

    Args:
        scene: the MjvScene (nothing is added when its geom buffer is full).
        start_m: (3,) float, world frame, m.
        end_m: (3,) float, world frame, m.
        radius_m: m.
        rgba: (4,) float, RGBA in [0, 1].
    """
    geom = _next_geom(scene)
    if geom is None:
        return
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                        _IDENTITY, np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius_m,
                         np.asarray(start_m, dtype=float), np.asarray(end_m, dtype=float))


def add_polyline(scene: mujoco.MjvScene, points_m: NDArray[np.float64], radius_m: float,
                 rgba: ArrayLike) -> None:
    """Capsules between consecutive points (n, 3); nothing for fewer than 2 points.

    Points closer than 1e-9 m to the one before get no capsule.

    Args:
        scene: the MjvScene.
        points_m: (n, 3) float, world frame, m.
        radius_m: m.
        rgba: (4,) float, RGBA in [0, 1].
    """
    for start, end in zip(points_m[:-1], points_m[1:], strict=True):
        if np.linalg.norm(end - start) > 1e-9:
            add_segment(scene, start, end, radius_m, rgba)


def add_cross(scene: mujoco.MjvScene, centre_m: ArrayLike, axis_a: ArrayLike, axis_b: ArrayLike,
              half_length_m: float, radius_m: float, rgba: ArrayLike) -> None:
    """An 'x' of two capsules through centre_m along the diagonals of the unit axes a, b.

    Args:
        scene: the MjvScene.
        centre_m: (3,) float, world frame, m.
        axis_a: (3,) float, unit vector a, world axes.
        axis_b: (3,) float, unit vector b, world axes (orthogonal to a).
        half_length_m: half the length of each capsule, m.
        radius_m: m.
        rgba: (4,) float, RGBA in [0, 1].
    """
    centre = np.asarray(centre_m, dtype=float)
    a, b = np.asarray(axis_a, dtype=float), np.asarray(axis_b, dtype=float)
    for direction in ((a + b) / np.sqrt(2.0), (a - b) / np.sqrt(2.0)):
        add_segment(scene, centre - half_length_m * direction, centre + half_length_m * direction,
                    radius_m, rgba)
