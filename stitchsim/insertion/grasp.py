"""Counter-traction: a grasper's jaws hold a stretch of the top surface and move it.

The jaws hold the material points X_j of the top edge y = H between ``position -+ width /
2`` (reference) and translate them rigidly: x(X_j) = X_j + offset, with the same
multiplier mechanism as the needle track (``problem.PointHold``). The grasp force is the
resultant of the holding forces, f_grasp = -sum_j lam_j (N per mm thickness, times the
thickness for the whole object).

The points are spaced at the local particle spacing (at least the two jaw ends): more
held points per particle would make the constraints nearly dependent, because the RK
field is smooth on the scale of the particle spacing.

Motion of a scenario's grasp (``GraspSpec``): the offset is ``pull_mm`` times the needle's
progress through the half turn, clip(|turn - turn_0| / pi, 0, 1), so the pull ramps in
with the stitch (zero offset: the jaws hold in place).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stitchsim.insertion.problem import NeedleTissue, PointHold
from stitchsim.needle_path import GraspPath
from stitchsim.scenario import GraspSpec


@dataclass(frozen=True)
class Grasp:
    """The held material: the jaws' reference centre (on the top edge), width and the
    held points, with their hold constraint rows (built once).

    Attributes:
        reference_mm: (2,) float, the jaws' centre on the undeformed top surface, mm.
        width_mm: the held stretch's width, mm.
        hold_at_rest: the points held at their reference positions.
    """

    reference_mm: np.ndarray  # (2,)
    width_mm: float
    hold_at_rest: PointHold  # the points held at their reference positions

    @classmethod
    def on_surface(cls, tissue: NeedleTissue, position_mm: float, width_mm: float) -> Grasp:
        """The grasp of the top surface between ``position_mm -+ width_mm / 2``.

        Args:
            tissue: the tissue (its particles set the spacing of the held points).
            position_mm: x of the jaws' centre on the top surface, mm.
            width_mm: the jaws' width, mm.

        Returns:
            The ``Grasp``, its points at least 2, spaced at most the local particle spacing.
        """
        H = tissue.scenario.tissue.height_mm
        model = tissue.model
        near = np.argmin(np.abs(model.particles[:, 0] - position_mm)
                         + np.abs(model.particles[:, 1] - H))
        spacing = float(model.particle_spacing[near])
        count = max(2, int(math.ceil(width_mm / spacing - 1e-9)) + 1)
        xs = np.linspace(position_mm - width_mm / 2, position_mm + width_mm / 2, count)
        points = np.column_stack([xs, np.full(count, H)])
        return cls(np.array([position_mm, H]), float(width_mm),
                   PointHold.of(tissue.disc, points, points))

    @classmethod
    def of_spec(cls, tissue: NeedleTissue, spec: GraspSpec) -> Grasp:
        """The grasp of a scenario's ``[grasp]`` (``on_surface``)."""
        return cls.on_surface(tissue, spec.position_mm, spec.width_mm)

    @classmethod
    def of_path(cls, tissue: NeedleTissue, path: GraspPath) -> Grasp:
        """The grasp of a plan's ``GraspPath`` (``on_surface``)."""
        return cls.on_surface(tissue, float(path.reference_mm[0]), path.width_mm)

    @property
    def points(self) -> np.ndarray:
        """(j, 2) float, the held points (reference), mm."""
        return self.hold_at_rest.points

    def hold(self, offset_mm: np.ndarray) -> PointHold:
        """The held points translated by ``offset_mm``.

        Args:
            offset_mm: (2,) float, the jaws' offset from their reference position, mm.

        Returns:
            The ``PointHold`` at the translated targets.
        """
        h = self.hold_at_rest
        return PointHold(h.points, h.rows, h.points + np.asarray(offset_mm, dtype=float))

    def force_on_tissue(self, multipliers: np.ndarray, thickness_mm: float) -> np.ndarray:
        """The resultant force of the jaws on the tissue, whole object.

        Args:
            multipliers: (2 j,) float, the hold's multipliers, N per mm thickness.
            thickness_mm: tissue thickness, mm.

        Returns:
            (2,) float, N.
        """
        return self.hold_at_rest.holding_forces(multipliers).sum(axis=0) * thickness_mm


def pull_progress(turn_rad: float, turn0_rad: float) -> float:
    """The needle's progress through its half turn, in [0, 1]: the ramp of a pull.

    Args:
        turn_rad: the rotation count now, rad.
        turn0_rad: the rotation count at step 0, rad.

    Returns:
        clip(|turn - turn_0| / pi, 0, 1), dimensionless.
    """
    return float(np.clip(abs(turn_rad - turn0_rad) / math.pi, 0.0, 1.0))


def spec_offset(spec: GraspSpec, turn_rad: float, turn0_rad: float) -> np.ndarray:
    """The jaws' offset of a scenario's grasp when the needle has turned to ``turn_rad``
    (``pull_mm`` ramped in with ``pull_progress``).

    Args:
        spec: the scenario's ``[grasp]``.
        turn_rad: the rotation count now, rad.
        turn0_rad: the rotation count at step 0, rad.

    Returns:
        (2,) float, mm.
    """
    return np.asarray(spec.pull_mm, dtype=float) * pull_progress(turn_rad, turn0_rad)
