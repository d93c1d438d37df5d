"""A plan: the needle poses a robot executes, one per insertion step.

A pose is the needle centre O (tissue plane, reference frame of the block, mm) and the
needle angle theta (rad, CCW from +x: the polar angle of the needle TIP about O). The
needle is rigid, so the pose fixes where every point of it is.

``kind`` says what each pose is for: ``"cut"`` poses are the steps in which the tip cuts
new material (step 1, 2, ... in order; the insertion brings the tip to the commanded
angle); ``"creep"`` poses are the short moves at the end, where the tip creeps to the
surface (their length is the insertion's end-of-stitch policy, the centre is the plan's);
the last pose, ``"exit"``, is where the tip has broken through the surface.
Later plans add a grasper pose per step (counter-traction).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

POSE_KINDS = ("cut", "creep", "exit")


@dataclass(frozen=True)
class NeedlePath:
    """Needle poses in execution order: ``centre_mm`` (k, 2), ``theta_rad`` (k,), ``kind``."""

    centre_mm: np.ndarray
    theta_rad: np.ndarray
    kind: tuple[str, ...]
    #: the rotation per cut step the plan was made with (rad), for steps beyond the path
    step_rad: float

    def __post_init__(self) -> None:
        centre = np.asarray(self.centre_mm, dtype=float).reshape(-1, 2)
        theta = np.asarray(self.theta_rad, dtype=float).reshape(-1)
        if len(centre) != len(theta) or len(theta) != len(self.kind):
            raise ValueError("centre_mm, theta_rad and kind need one entry per pose")
        if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(theta))):
            raise ValueError("a needle path must be finite")
        if any(k not in POSE_KINDS for k in self.kind):
            raise ValueError(f"pose kinds must be one of {POSE_KINDS}")
        object.__setattr__(self, "centre_mm", centre)
        object.__setattr__(self, "theta_rad", theta)

    def __len__(self) -> int:
        return len(self.kind)

    def poses(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """(centres (c, 2), angles (c,)) of the poses of ``kind``, in order."""
        mask = np.array([k == kind for k in self.kind], dtype=bool).reshape(-1)
        return self.centre_mm[mask], self.theta_rad[mask]

    @property
    def exit_pose(self) -> tuple[np.ndarray, float] | None:
        """(centre, angle) of the exit pose, or None if the path has none."""
        if self.kind and self.kind[-1] == "exit":
            return self.centre_mm[-1], float(self.theta_rad[-1])
        return None

    def to_dict(self) -> dict[str, Any]:
        return {"centre_mm": self.centre_mm.tolist(), "theta_rad": self.theta_rad.tolist(),
                "kind": list(self.kind), "step_rad": self.step_rad}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NeedlePath:
        return cls(np.array(data["centre_mm"], dtype=float),
                   np.array(data["theta_rad"], dtype=float), tuple(data["kind"]),
                   float(data["step_rad"]))
