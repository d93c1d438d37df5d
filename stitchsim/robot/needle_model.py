"""The needle in the robot scene: the rigid circular needle that the driver's jaws hold.

``NeedleGeometry`` is the scenario's ``[needle]`` (radius R and wire diameter in mm, the arc
in rad). ``_build_needle`` builds it on the arm's body ``jaws`` in an ``mujoco.MjSpec`` (in
metres): capsule segments of the wire's radius on the radius-R circle, with the sites
``needle_centre``, ``needle_tip``, ``needle_grasp`` and ``needle_swage``, attached for
``RobotConfig.grasp_from_swage_rad`` and the stitch direction (clockwise: body over local
angles [0, arc]; counter-clockwise: the mirrored needle, body over [-arc, 0], so that the
site frame's z axis stays +n_t). stitchsim.robot.scene (the Panda) and
stitchsim.robot.psm_scene (the PSM) call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.errors import InputError
from stitchsim.needles import DEFAULT_NEEDLE, NEEDLE_PRESETS
from stitchsim.robot.frames import MM_TO_M

CLOCKWISE = -1
COUNTER_CLOCKWISE = 1

NEEDLE_SEGMENT_RAD = math.pi / 18.0
"""Largest arc per capsule segment of the needle wire (rad): 18 segments for a 1/2 circle."""

NEEDLE_DENSITY_KG_M3 = 7850.0
"""Surgical steel [EST]; the needle's mass and inertia come from its capsules."""

NEEDLE_RGBA = (0.85, 0.85, 0.9, 1.0)
NEEDLE_CENTRE_SITE_SIZE_M = 0.001
NEEDLE_SITE_SIZE_M = 0.0006


_SH = NEEDLE_PRESETS[DEFAULT_NEEDLE]


@dataclass(frozen=True)
class NeedleGeometry:
    """The rigid circular needle the driver holds (the scenario's ``[needle]``).

    Attributes:
        radius_mm: radius R of the needle's circle (wire centre line), mm.
        arc_rad: angle the needle spans about its centre, rad (pi: a 1/2 circle).
        wire_diameter_mm: diameter of the wire (the capsules), mm.

    Raises:
        InputError: a size not finite and > 0, an arc over 2 pi, or a wire not thinner than
            the radius.
    """

    radius_mm: float = _SH.radius_mm
    arc_rad: float = _SH.arc_rad
    wire_diameter_mm: float = _SH.wire_diameter_mm

    def __post_init__(self) -> None:
        for name in ("radius_mm", "arc_rad", "wire_diameter_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"needle: {name} must be > 0, got {value!r}")
        if self.arc_rad > 2.0 * math.pi:
            raise InputError(f"needle: arc_rad must be <= 2 pi, got {self.arc_rad!r}")
        if self.wire_diameter_mm >= self.radius_mm:
            raise InputError(
                f"needle: wire_diameter_mm ({self.wire_diameter_mm:g}) must be less than "
                f"radius_mm ({self.radius_mm:g})"
            )

    @classmethod
    def of(cls, needle: Any) -> NeedleGeometry:
        """The needle of a scenario's ``needle`` section (radius, arc, wire diameter).

        Args:
            needle: an object with ``radius_mm`` (mm) and, optionally, ``arc_rad`` (rad)
                and ``wire_diameter_mm`` (mm); the SH needle's where they are missing.

        Returns:
            The ``NeedleGeometry``.
        """
        return cls(
            float(needle.radius_mm),
            float(getattr(needle, "arc_rad", _SH.arc_rad)),
            float(getattr(needle, "wire_diameter_mm", _SH.wire_diameter_mm)),
        )

    @property
    def radius_m(self) -> float:
        """R in metres."""
        return self.radius_mm * MM_TO_M

    @property
    def wire_radius_m(self) -> float:
        """Half the wire diameter, metres."""
        return 0.5 * self.wire_diameter_mm * MM_TO_M

    @property
    def segments(self) -> int:
        """Number of capsules along the arc (each at most NEEDLE_SEGMENT_RAD)."""
        return max(1, math.ceil(self.arc_rad / NEEDLE_SEGMENT_RAD - 1e-9))


def _z_rotation_quat(angle_rad: float) -> NDArray[np.float64]:
    """Quaternion (w, x, y, z) of a rotation by angle_rad about z."""
    return np.array([math.cos(angle_rad / 2), 0.0, 0.0, math.sin(angle_rad / 2)])


def _build_needle(
    spec: mujoco.MjSpec, needle: NeedleGeometry, grasp_from_swage_rad: float, direction: int
) -> None:
    """Build the needle body on the jaws for the grasp angle and stitch direction.

    Needle frame (= site needle_centre): origin at the needle centre, z = rotation axis
    (= shaft axis), x toward the tip. The body spans local angles s * [0, arc] (s = +1
    clockwise stitch, -1 counter-clockwise: the mirrored needle), tip at 0, swage at s arc;
    the grasp is at phi = s * (arc - grasp_from_swage_rad). The jaws frame has x along the
    needle's radial direction at the grasp, so the needle sits at pos = (-R, 0, 0), rotated
    by -phi about z. Grasping near the swage keeps the back of the needle out of the tissue:
    for the default grasp (0.35 rad) the grasp point is above the tissue surface for most of
    a 1/2-circle stitch (tip angle theta in (-pi + 0.35, 0.35)).

    The wire is ``needle.segments`` capsules of the wire's radius whose ends lie on the
    radius-R circle. The jaw geoms (``jaw_upper`` / ``jaw_lower``, if the arm has them) are
    moved to close on the wire: their inner faces touch its surface. A ``needle`` body
    already in the arm file is replaced.
    """
    jaws = spec.body("jaws")
    if jaws is None:
        raise InputError("the arm has no body 'jaws' to hold the needle")
    old = spec.body("needle")
    if old is not None:
        spec.delete(old)
    radius = needle.radius_m
    wire_radius = needle.wire_radius_m
    side = 1.0 if direction == CLOCKWISE else -1.0
    if not 0.0 < grasp_from_swage_rad < needle.arc_rad:
        raise InputError(
            f"robot.grasp_from_swage_rad: {grasp_from_swage_rad:g} rad is not on the needle "
            f"(arc {needle.arc_rad:g} rad)"
        )
    grasp_angle = side * (needle.arc_rad - grasp_from_swage_rad)
    swage_angle = side * needle.arc_rad
    body = jaws.add_body(
        name="needle", pos=[-radius, 0.0, 0.0], quat=_z_rotation_quat(-grasp_angle), gravcomp=1.0
    )
    body.add_site(
        name="needle_centre", size=[NEEDLE_CENTRE_SITE_SIZE_M, 0, 0], rgba=[0.0, 1.0, 0.0, 1.0]
    )
    for name, angle, rgba in (
        ("needle_tip", 0.0, [1.0, 0.0, 0.0, 1.0]),
        ("needle_grasp", grasp_angle, [0.0, 0.0, 1.0, 1.0]),
        ("needle_swage", swage_angle, [1.0, 1.0, 0.0, 1.0]),
    ):
        body.add_site(
            name=name,
            pos=[radius * math.cos(angle), radius * math.sin(angle), 0.0],
            size=[NEEDLE_SITE_SIZE_M, 0, 0],
            rgba=rgba,
        )
    angles = side * np.linspace(0.0, needle.arc_rad, needle.segments + 1)
    points = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    for index, (start, end) in enumerate(zip(points[:-1], points[1:], strict=True)):
        body.add_geom(
            name=f"needle_wire_{index:02d}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[start[0], start[1], 0.0, end[0], end[1], 0.0],
            size=[wire_radius, 0.0, 0.0],
            density=NEEDLE_DENSITY_KG_M3,
            contype=0,
            conaffinity=0,
            group=1,
            rgba=list(NEEDLE_RGBA),
        )
    for name, sign in (("jaw_upper", 1.0), ("jaw_lower", -1.0)):
        jaw = spec.geom(name)
        if jaw is not None:
            jaw.pos = [sign * (wire_radius + jaw.size[0]), jaw.pos[1], jaw.pos[2]]
