"""Joint trajectory of a stitch (IK output) and its JSON / CSV writers (atomic)."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stitchsim.files import atomic_write_text


@dataclass(frozen=True)
class GraspTrajectory:
    """The forceps' part of a two-arm trajectory, one row per waypoint (M waypoints).

    Attributes:
        centre_mm: (M, 2) the plan's jaws' centre (tissue plane, mm).
        centre_world_m: (M, 3) position of site grasp_centre given by mj_kinematics for the
            trajectory's q on the compiled scene, m.
        quat_world: (M, 4) its orientation, quaternion (w, x, y, z), w >= 0.
        position_error_m: (M,) |p_site - p_target| after the IK, m.
        orientation_error_rad: (M,) angle of R_target^T R_site after the IK, rad.
        converged: (M,) the grasp site within the IK tolerances.
        needle_converged: (M,) the needle site within the IK tolerances.
    """

    centre_mm: NDArray[np.float64]
    centre_world_m: NDArray[np.float64]
    quat_world: NDArray[np.float64]
    position_error_m: NDArray[np.float64]
    orientation_error_rad: NDArray[np.float64]
    converged: NDArray[np.bool_]
    needle_converged: NDArray[np.bool_]


@dataclass(frozen=True)
class JointTrajectory:
    """Joint positions along a stitch, one row per waypoint (M waypoints, n joints).

    Attributes:
        joint_names: the n actuated joints, in the order of the columns of q.
        step_time_s: duration of one insertion step, s.
        step: (M,) fractional insertion step of each waypoint.
        time_s: (M,) time since the stitch start, s.
        theta_rad: (M,) needle tip angle (tissue plane, rad).
        centre_mm: (M, 2) needle centre (tissue plane, mm).
        q: (M, n) joint positions, rad (m for a prismatic joint: the PSM's
            outer_insertion).
        needle_centre_world_m: (M, 3) position of site needle_centre given by mj_kinematics
            for q on the compiled scene, m.
        needle_quat_world: (M, 4) its orientation, quaternion (w, x, y, z), w >= 0.
        ik_iterations: (M,) IK iterations spent on the waypoint.
        position_error_m: (M,) |p_site - p_target| after the IK, m.
        orientation_error_rad: (M,) angle of R_target^T R_site after the IK, rad.
        converged: (M,) both errors within the IK tolerances (with two arms: those of
            every site, the needle's and the grasp's).
        needle_tip_world_m: (M, 3) position of site needle_tip for q, m; or None.
        grasp: the forceps' poses (two arms: q holds both arms' joints), or None.
    """

    joint_names: tuple[str, ...]
    step_time_s: float
    step: NDArray[np.float64]
    time_s: NDArray[np.float64]
    theta_rad: NDArray[np.float64]
    centre_mm: NDArray[np.float64]
    q: NDArray[np.float64]
    needle_centre_world_m: NDArray[np.float64]
    needle_quat_world: NDArray[np.float64]
    ik_iterations: NDArray[np.int64]
    position_error_m: NDArray[np.float64]
    orientation_error_rad: NDArray[np.float64]
    converged: NDArray[np.bool_]
    needle_tip_world_m: NDArray[np.float64] | None = None
    grasp: GraspTrajectory | None = None

    def __len__(self) -> int:
        return self.step.size

    @property
    def waypoints(self) -> list[dict[str, Any]]:
        """One plain dict per waypoint (the JSON ``waypoints`` list)."""
        rows = [
            {
                "step": float(self.step[i]),
                "time_s": float(self.time_s[i]),
                "theta_rad": float(self.theta_rad[i]),
                "centre_mm": self.centre_mm[i].tolist(),
                "q": self.q[i].tolist(),
                "needle_centre_world_m": self.needle_centre_world_m[i].tolist(),
                "needle_quat_world": self.needle_quat_world[i].tolist(),
                "ik_iterations": int(self.ik_iterations[i]),
                "position_error_m": float(self.position_error_m[i]),
                "orientation_error_rad": float(self.orientation_error_rad[i]),
                "converged": bool(self.converged[i]),
            }
            for i in range(len(self))
        ]
        if self.needle_tip_world_m is not None:
            for row, tip in zip(rows, self.needle_tip_world_m, strict=True):
                row["needle_tip_world_m"] = tip.tolist()
        if self.grasp is not None:
            g = self.grasp
            for i, row in enumerate(rows):
                row["grasp_centre_mm"] = g.centre_mm[i].tolist()
                row["grasp_centre_world_m"] = g.centre_world_m[i].tolist()
                row["grasp_quat_world"] = g.quat_world[i].tolist()
                row["grasp_position_error_m"] = float(g.position_error_m[i])
                row["grasp_orientation_error_rad"] = float(g.orientation_error_rad[i])
        return rows

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary: joint_names, step_time_s, quat_convention, waypoints."""
        return {
            "joint_names": list(self.joint_names),
            "step_time_s": self.step_time_s,
            "quat_convention": "wxyz (MuJoCo), w >= 0",
            "waypoints": self.waypoints,
        }

    def write_json(self, path: str | Path) -> Path:
        """Write to_dict() as JSON, atomically (temporary file + os.replace).

        Args:
            path: the output file (its folder is created).

        Returns:
            ``path`` as a ``Path``.
        """
        return _write_atomic(Path(path), json.dumps(self.to_dict(), indent=1) + "\n")

    def csv_header(self) -> list[str]:
        """Column names of the CSV file (with a grasp: the grasp_* columns after q)."""
        grasp = [] if self.grasp is None else [
            "grasp_centre_x_mm", "grasp_centre_y_mm", "grasp_x_m", "grasp_y_m", "grasp_z_m",
            "grasp_qw", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_position_error_m",
            "grasp_orientation_error_rad"]
        return [
            "step",
            "time_s",
            "theta_rad",
            "centre_x_mm",
            "centre_y_mm",
            *[f"q_{name}" for name in self.joint_names],
            "needle_x_m",
            "needle_y_m",
            "needle_z_m",
            "needle_qw",
            "needle_qx",
            "needle_qy",
            "needle_qz",
            *grasp,
            "ik_iterations",
            "position_error_m",
            "orientation_error_rad",
            "converged",
        ]

    def write_csv(self, path: str | Path) -> Path:
        """Write one row per waypoint as CSV, atomically (temporary file + os.replace).

        The columns are ``csv_header()``: lengths mm or m, angles rad, as the column names
        say; the q columns rad (m for a prismatic joint).

        Args:
            path: the output file (its folder is created).

        Returns:
            ``path`` as a ``Path``.
        """
        table = np.column_stack(
            [
                self.step,
                self.time_s,
                self.theta_rad,
                self.centre_mm,
                self.q,
                self.needle_centre_world_m,
                self.needle_quat_world,
                *([] if self.grasp is None else [
                    self.grasp.centre_mm, self.grasp.centre_world_m, self.grasp.quat_world,
                    self.grasp.position_error_m, self.grasp.orientation_error_rad]),
            ]
        )
        lines = [",".join(self.csv_header())]
        for row, iterations, pos_err, rot_err, ok in zip(
            table,
            self.ik_iterations,
            self.position_error_m,
            self.orientation_error_rad,
            self.converged,
            strict=True,
        ):
            values = [repr(float(v)) for v in row]
            values += [
                str(int(iterations)),
                repr(float(pos_err)),
                repr(float(rot_err)),
                str(bool(ok)),
            ]
            lines.append(",".join(values))
        return _write_atomic(Path(path), "\n".join(lines) + "\n")


def read_csv_rows(path: str | Path) -> list[dict[str, str]]:
    """Read a trajectory CSV back as a list of {column: text} rows (for checks and tools).

    Args:
        path: a file written by ``JointTrajectory.write_csv``.

    Returns:
        One dict per waypoint row, the values as written (text).
    """
    with Path(path).open(newline="") as handle:
        return list(csv.DictReader(handle))


def _write_atomic(path: Path, text: str) -> Path:
    """Write text to path atomically (``stitchsim.files``), creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, text)
