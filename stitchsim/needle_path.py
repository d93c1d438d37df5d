"""A plan: the needle poses a robot executes, one per insertion step.

A pose is the needle centre O (tissue plane, reference frame of the block, mm) and the
needle angle theta (rad, CCW from +x: the polar angle of the needle TIP about O). The
needle is rigid, so the pose fixes where every point of it is.

``kind`` says what each pose is for: ``"cut"`` poses are the steps in which the tip cuts
new material (step 1, 2, ... in order; the insertion brings the tip to the commanded
angle); ``"creep"`` poses are the short moves at the end, where the tip creeps to the
surface (their length is the insertion's end-of-stitch policy, the centre is the plan's);
the last pose, ``"exit"``, is where the tip has broken through the surface.

A counter-traction plan adds the grasper: ``GraspPath`` says which stretch of the top
surface the jaws hold and where the jaws' centre is (tissue plane, mm) at every pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

POSE_KINDS = ("cut", "creep", "exit")


@dataclass(frozen=True)
class GraspPath:
    """The grasper's part of a plan: its jaws hold the material of the top surface
    between ``reference_mm[0] -+ width_mm / 2`` (reference, y = H) and translate it so
    that the jaws' centre is at ``centre_mm[k]`` (deformed, tissue plane, mm) at pose k
    of the needle path (same order as the needle poses). The jaws do not rotate.

    ``offsets_mm`` = centre_mm - reference_mm is the jaws' motion per pose; a grasp that
    holds in place has zero offsets.

    Attributes:
        reference_mm: (2,) float, the jaws' centre on the undeformed top surface, mm.
        width_mm: the held stretch's width, mm.
        centre_mm: (k, 2) float, the jaws' centre at each pose (deformed), mm.

    Raises:
        ValueError: a value that is not finite, or a width that is not positive.
    """

    reference_mm: np.ndarray  # (2,) jaws' centre on the undeformed top surface
    width_mm: float
    centre_mm: np.ndarray  # (k, 2)

    def __post_init__(self) -> None:
        reference = np.asarray(self.reference_mm, dtype=float).reshape(2)
        centre = np.asarray(self.centre_mm, dtype=float).reshape(-1, 2)
        if not (np.all(np.isfinite(reference)) and np.all(np.isfinite(centre))
                and math.isfinite(self.width_mm) and self.width_mm > 0):
            raise ValueError("a grasp path must be finite, with a positive width")
        object.__setattr__(self, "reference_mm", reference)
        object.__setattr__(self, "centre_mm", centre)
        object.__setattr__(self, "width_mm", float(self.width_mm))

    @property
    def offsets_mm(self) -> np.ndarray:
        """(k, 2) the jaws' displacement from their reference position, per pose."""
        return self.centre_mm - self.reference_mm

    def to_dict(self) -> dict[str, Any]:
        """The grasp path as JSON values (arrays as lists)."""
        return {"reference_mm": self.reference_mm.tolist(), "width_mm": self.width_mm,
                "centre_mm": self.centre_mm.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GraspPath:
        """The grasp path of ``to_dict``'s values."""
        return cls(np.array(data["reference_mm"], dtype=float), float(data["width_mm"]),
                   np.array(data["centre_mm"], dtype=float))


@dataclass(frozen=True)
class NeedlePath:
    """Needle poses in execution order.

    Attributes:
        centre_mm: (k, 2) float, the needle centre O per pose, mm.
        theta_rad: (k,) float, the needle angle per pose (the tip's polar angle about O,
            CCW from +x), rad.
        kind: one of ``POSE_KINDS`` per pose.
        step_rad: the rotation per cut step the plan was made with, rad, for steps beyond
            the path.
        grasp: the grasper's poses (counter-traction), one per needle pose; None: no grasp.

    Raises:
        ValueError: the arrays differ in length, a value is not finite, a kind is unknown,
            or the grasp path has another number of poses.
    """

    centre_mm: np.ndarray
    theta_rad: np.ndarray
    kind: tuple[str, ...]
    #: the rotation per cut step the plan was made with (rad), for steps beyond the path
    step_rad: float
    #: the grasper's poses (counter-traction), one per needle pose; None: no grasp
    grasp: GraspPath | None = None

    def __post_init__(self) -> None:
        centre = np.asarray(self.centre_mm, dtype=float).reshape(-1, 2)
        theta = np.asarray(self.theta_rad, dtype=float).reshape(-1)
        if len(centre) != len(theta) or len(theta) != len(self.kind):
            raise ValueError("centre_mm, theta_rad and kind need one entry per pose")
        if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(theta))):
            raise ValueError("a needle path must be finite")
        if any(k not in POSE_KINDS for k in self.kind):
            raise ValueError(f"pose kinds must be one of {POSE_KINDS}")
        if self.grasp is not None and len(self.grasp.centre_mm) != len(theta):
            raise ValueError("a grasp path needs one grasper pose per needle pose")
        object.__setattr__(self, "centre_mm", centre)
        object.__setattr__(self, "theta_rad", theta)

    def __len__(self) -> int:
        return len(self.kind)

    def poses(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """The poses of one kind, in order.

        Args:
            kind: one of ``POSE_KINDS``.

        Returns:
            (centres, (c, 2) float, mm; angles, (c,) float, rad).
        """
        mask = np.array([k == kind for k in self.kind], dtype=bool).reshape(-1)
        return self.centre_mm[mask], self.theta_rad[mask]

    def pose_index(self, step: int, kind: str, creep_index: int = 0) -> int:
        """The pose (index into the path) for insertion step ``step`` of ``kind``: the exit
        pose; the ``creep_index``-th creep pose (beyond them the last); else cut pose
        ``step`` (beyond them the last). A path without creep or exit poses answers with
        its cut poses.

        Args:
            step: the insertion step, 1, 2, ... (cut pose ``step`` is index step - 1 among
                the cut poses).
            kind: "cut", "creep" or "exit".
            creep_index: creep steps: 1, 2, ... (index creep_index - 1 among the creep
                poses, so 0 gives the last).

        Returns:
            The pose's index into the path.
        """
        if kind == "exit" and self.exit_pose is not None:
            return len(self) - 1
        creep = np.flatnonzero([k == "creep" for k in self.kind])
        if kind == "creep" and len(creep):
            return int(creep[min(creep_index, len(creep)) - 1])
        cut = np.flatnonzero([k == "cut" for k in self.kind])
        return int(cut[min(step, len(cut)) - 1])

    @property
    def exit_pose(self) -> tuple[np.ndarray, float] | None:
        """(centre, (2,) float, mm; angle, rad) of the exit pose, or None if the path has
        none."""
        if self.kind and self.kind[-1] == "exit":
            return self.centre_mm[-1], float(self.theta_rad[-1])
        return None

    def to_dict(self) -> dict[str, Any]:
        """The path as JSON values (arrays as lists)."""
        return {"centre_mm": self.centre_mm.tolist(), "theta_rad": self.theta_rad.tolist(),
                "kind": list(self.kind), "step_rad": self.step_rad,
                "grasp": None if self.grasp is None else self.grasp.to_dict()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NeedlePath:
        """The path of ``to_dict``'s values."""
        return cls(np.array(data["centre_mm"], dtype=float),
                   np.array(data["theta_rad"], dtype=float), tuple(data["kind"]),
                   float(data["step_rad"]),
                   None if data.get("grasp") is None else GraspPath.from_dict(data["grasp"]))
