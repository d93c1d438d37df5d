"""What the robot scene, its needle and its forceps share (stitchsim.robot.scene builds
the scene from them; stitchsim.robot.forceps places the second arm with them).

* ``TissueBlock``: the tissue block's size, mm (W along x_t, H along y_t, depth along n_t);
* ``ARM_FILE``: the default arm file (models/panda.xml), for both arms;
* the table's footprint around the block (``_table_footprint_mm``, mm, in the tissue plane
  x_t and along n_t, as stitchsim.robot.scene resizes the table);
* the arm base's orientation in tissue axes (``base_rotation_in_tissue``) and the square
  pedestal under a base (PEDESTAL_HALF_WIDTH_M, m);
* ``_set_quat``: set an MjSpec body's or camera's orientation as a quaternion (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.errors import InputError
from stitchsim.package_data import MODELS_DIR

ARM_FILE = MODELS_DIR / "panda.xml"
"""The default arm file (the Panda with its needle driver), for both arms."""

TABLE_EDGE_GAP_MM = 5.0
"""Distance from the block's near face (n_t = -thickness/2) to the table edge, mm."""

TABLE_MARGIN_X_MM = 350.0
TABLE_DEPTH_MM = 600.0
PEDESTAL_HALF_WIDTH_M = 0.12


@dataclass(frozen=True)
class TissueBlock:
    """Tissue block size, mm: cross-section width W (x_t), height H (y_t), depth (n_t).

    Attributes:
        width_mm: W, along x_t, mm.
        height_mm: H, along y_t, mm.
        thickness_mm: the depth along n_t, mm (the tissue plane is its mid-plane).

    Raises:
        InputError: a size not finite and > 0.
    """

    width_mm: float = 100.0
    height_mm: float = 100.0
    thickness_mm: float = 40.0

    def __post_init__(self) -> None:
        for name in ("width_mm", "height_mm", "thickness_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"tissue block: {name} must be > 0, got {value!r}")

    @classmethod
    def of(cls, tissue) -> TissueBlock:
        """The block of a scenario's ``tissue`` section (width, height, thickness).

        Args:
            tissue: an object with ``width_mm``, ``height_mm`` and ``thickness_mm`` (mm).

        Returns:
            The ``TissueBlock``.
        """
        return cls(tissue.width_mm, tissue.height_mm, tissue.thickness_mm)


def base_rotation_in_tissue(yaw_deg: float) -> NDArray[np.float64]:
    """(3, 3) axes of the arm base in tissue axes: x = (sin yaw, 0, cos yaw), z = y_t.

    Args:
        yaw_deg: the base's rotation about y_t, degrees (0: x along +n_t).

    Returns:
        (3, 3) float, the base's x, y, z axes as columns, tissue axes (x_t, y_t, n_t).
    """
    yaw = math.radians(yaw_deg)
    x_axis = np.array([math.sin(yaw), 0.0, math.cos(yaw)])
    z_axis = np.array([0.0, 1.0, 0.0])
    return np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])


def _set_quat(element: mujoco.MjsBody | mujoco.MjsCamera, quat: NDArray[np.float64]) -> None:
    """Set ``element``'s orientation to the quaternion ``quat`` (w, x, y, z)."""
    element.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    element.quat = quat


def _table_footprint_mm(block: TissueBlock) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x_t range, n_t range) of the table top, mm (as _resize_environment builds it)."""
    edge = -(0.5 * block.thickness_mm + TABLE_EDGE_GAP_MM)
    half_x = 0.5 * block.width_mm + TABLE_MARGIN_X_MM
    return ((0.5 * block.width_mm - half_x, 0.5 * block.width_mm + half_x),
            (edge, edge + TABLE_DEPTH_MM))
