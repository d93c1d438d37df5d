"""Can the arm do this stitch? IK, clearance, dexterity, speed and torque, per waypoint.

For every IK waypoint (stitchsim.robot.ik) the checks, in the order in which a waypoint's
failure reason is chosen:

``unreachable``  the IK did not bring the needle_centre site within 0.01 mm / 0.1 mrad of
                 the target, and a diagnostic IK that ignores joint ranges and collisions
                 (started from the previous waypoint) does not reach it either: the pose is
                 outside the arm's workspace from this placement.
``joint_limit``  the pose is reachable only with a joint outside its range (the diagnostic
                 IK converges there), or the IK solution is closer than
                 ``min_joint_margin_rad`` to a joint limit.
``insertion_limit``, ``wrist_limit`` (the dVRK PSM) the joint nearest its limit is
                 outer_insertion (the shaft too short or too deep; its margin is in m, so
                 ``min_joint_margin_rad`` = 0.01 means 10 mm), or outer_wrist_pitch /
                 outer_wrist_yaw; ``joint_limit`` for the PSM's other joints.
``collision``    an arm geom (links, adapter, proximal shaft) is closer than
                 ``min_clearance_m`` to the table, the tissue or the clamp (the IK keeps
                 5 mm where it can), or the diagnostic IK reaches the pose only through a
                 collision.
``shaft_tissue_collision`` (the dVRK PSM) the closest pair of a ``collision`` is a
                 shaft capsule and the tissue: the shaft passes through the tissue.
``arm_collision`` (two arms) a geom of the needle arm is closer than ``min_clearance_m``
                 to one of the grasper arm (the IK keeps 5 mm); reported for both arms.
``singular``     sigma_min(J) < ``min_singular_value_m``, J = [J_v; l J_w] the 6 x n Jacobian
                 of the needle_centre site with its angular rows scaled by the length
                 l = ``characteristic_length_m`` (0.1 m) so that both blocks are in m/rad.
                 Yoshikawa's measure w = sqrt(det(J J^T)) = prod(sigma_i) is reported too.
``velocity``     max_j |dq_j/dt| / dq_max_j > 1 at the stitch's speed, dq/dt the backward
                 difference of the waypoints over their time step (waypoint 0: at rest).
``force``        max_j |tau_j| / tau_max_j > 1 in the dynamic replay (stitchsim.robot.replay)
                 over the steps leading to the waypoint.

With the PSM the summary adds ``port_to_needle_mm`` (min and max distance from the port,
the rcm site, to the needle_centre site; ``port_to_grasp_mm`` for the forceps arm), and
the per-joint margins are in the joints' units (rad; m for outer_insertion).

The verdict is ``feasible`` if no waypoint fails; otherwise ``infeasible`` with the first
failing waypoint and its reason.

Two arms (a plan with a grasp): every check is made for each arm on its own joints and its
own site (needle_centre / grasp_centre; the grasp's IK target and tracking, its joints'
margins, speeds and actuator forces, its geoms' clearance), plus the arm-to-arm distance.
The first failing waypoint is the earliest over both arms; at it the reason is the first
in REASONS over both arms (the needle arm first on a tie), and ``arm`` names the arm
("needle", "grasper", or "both" for ``arm_collision``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from stitchsim.robot import psm
from stitchsim.robot.config import RobotConfig
from stitchsim.robot.ik import (
    GraspTarget,
    IkSettings,
    NeedleIk,
    grasp_targets,
    solve_stitch_ik,
)
from stitchsim.robot.needle_model import NeedleGeometry
from stitchsim.robot.replay import ReplayResult, ReplaySettings, replay_trajectory
from stitchsim.robot.scene import RobotScene, build_scenario_scene, build_scene
from stitchsim.robot.scene_common import TissueBlock
from stitchsim.robot.stitch import Stitch
from stitchsim.robot.trajectory import JointTrajectory

REASONS = ("unreachable", "joint_limit", "insertion_limit", "wrist_limit", "collision",
           "shaft_tissue_collision", "arm_collision", "singular", "velocity", "force")
"""Failure reasons, in the order of precedence at one waypoint."""

DISTANCE_CUTOFF_M = 0.2
"""Geom distances are computed up to this value; larger ones are reported as the cutoff."""


@dataclass(frozen=True)
class FeasibilityThresholds:
    """Pass/fail thresholds (units in the names).

    Attributes:
        min_joint_margin_rad: a joint nearer than this to a limit fails, rad (m for the
            PSM's outer_insertion: 0.01 is 10 mm).
        min_clearance_m: a checked geom pair nearer than this fails, m.
        min_singular_value_m: sigma_min(J) below this fails (``singular``), m/rad.
        characteristic_length_m: l, the scale of J's angular rows, m.
        max_velocity_ratio: max_j |dq_j/dt| / dq_max_j above this fails (``velocity``).
        max_torque_ratio: max_j |tau_j| / tau_max_j above this fails (``force``).
    """

    min_joint_margin_rad: float = 0.01
    min_clearance_m: float = 0.0
    min_singular_value_m: float = 0.01
    characteristic_length_m: float = 0.1
    max_velocity_ratio: float = 1.0
    max_torque_ratio: float = 1.0


@dataclass(frozen=True)
class WaypointCheck:
    """Every check at one waypoint (lengths in the names' units), for one arm.

    Attributes:
        index: the waypoint m (a row of the trajectory).
        step: its fractional insertion step.
        time_s: its planned time since the start of the stitch, s.
        theta_rad: the needle tip angle (tissue plane), rad.
        reachable: the arm's site (needle_centre or grasp_centre) within the IK tolerances.
        position_error_m: |p - p*| of that site after the IK, world frame, m.
        orientation_error_rad: rotation angle of R*^T R of that site after the IK, rad.
        ik_iterations: IK iterations spent on the waypoint (one QP for both arms).
        joint_margin_rad: the arm's smallest distance of a joint to its limit (negative
            outside the range), rad (m for outer_insertion).
        nearest_limit_joint: the joint of that margin.
        velocity_ratio: max_j |dq_j/dt| / dq_max_j over the arm's joints.
        fastest_joint: the joint of that ratio.
        min_distance_m: the arm's smallest geom distance to the environment (negative:
            penetration; DISTANCE_CUTOFF_M if none is nearer), m.
        closest_pair: (arm geom, environment geom) names of that distance.
        min_singular_value_m: sigma_min(J) of the arm's site (module docstring), m/rad.
        manipulability: Yoshikawa's w = prod(sigma_i) of the same J.
        tracking_error_mm: replay: |p_site(t_m) - p_planned_m| of the arm's site, mm.
        torque_ratio: replay: max_j |tau_j| / tau_max_j over the arm's joints in the steps
            up to the waypoint.
        failures: the failed checks, in REASONS order.
    """

    index: int
    step: float
    time_s: float
    theta_rad: float
    reachable: bool
    position_error_m: float
    orientation_error_rad: float
    ik_iterations: int
    joint_margin_rad: float
    nearest_limit_joint: str
    velocity_ratio: float
    fastest_joint: str
    min_distance_m: float
    closest_pair: tuple[str, str]
    min_singular_value_m: float
    manipulability: float
    tracking_error_mm: float
    torque_ratio: float
    failures: tuple[str, ...] = ()
    #: two arms: the smallest needle-arm-to-grasper distance (m) and that pair of geoms
    arm_distance_m: float | None = None
    arm_pair: tuple[str, str] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; the arm-to-arm fields only with two arms."""
        out = asdict(self)
        out["closest_pair"] = list(self.closest_pair)
        out["failures"] = list(self.failures)
        if self.arm_distance_m is None:
            out.pop("arm_distance_m")
            out.pop("arm_pair")
        else:
            out["arm_pair"] = list(self.arm_pair or ())
        return out


@dataclass(frozen=True)
class ArmReport:
    """The second arm's (the forceps') checks: its joints, per waypoint, extremes.

    Attributes:
        joint_names: the arm's joints.
        waypoints: one ``WaypointCheck`` per waypoint, of this arm.
        summary: whole-stitch extremes of this arm (the per-arm keys of
            ``FeasibilityReport.summary``, with ``max_torque_ratio_per_joint``;
            ``port_to_grasp_mm`` with the PSM).
    """

    joint_names: tuple[str, ...]
    waypoints: list[WaypointCheck]
    summary: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {"joint_names": list(self.joint_names), "summary": self.summary,
                "waypoints": [w.to_dict() for w in self.waypoints]}


@dataclass(frozen=True)
class FeasibilityReport:
    """Verdict, first failure, per-waypoint checks and whole-stitch extremes.

    ``waypoints``, ``summary`` and ``joint_names`` are the needle arm's (the only arm of a
    plan without a grasp). With two arms, ``grasper`` holds the forceps' arm's, ``arm``
    names the arm of the first failure ("needle", "grasper", or "both" for
    ``arm_collision``), ``arm_to_arm`` the closest approach of the arms, and
    ``all_joint_names`` both arms' joints (the trajectory's columns).

    Attributes:
        verdict: "feasible" or "infeasible".
        first_failing_waypoint: the earliest failing waypoint over the arms; None if none.
        reason: its failure reason (one of REASONS); None if none.
        detail: one line on that failure ("all waypoints pass" if none).
        waypoints: one ``WaypointCheck`` per waypoint, of the needle arm.
        summary: the needle arm's whole-stitch extremes (``max_position_error_m``,
            ``max_orientation_error_rad``, ``min_joint_margin_rad`` and
            ``max_velocity_ratio`` per joint, ``min_distance_m``, ``min_singular_value_m``,
            ``min_manipulability``, ``max_tracking_error_mm``, ``max_torque_ratio``, IK
            iteration counts; ``min_arm_distance_m`` with two arms, ``port_to_needle_mm``
            with the PSM).
        joint_names: the needle arm's joints.
        thresholds: the thresholds checked against.
        replay: ``ReplayResult.to_dict()`` of the replay.
        arm: two arms: "needle", "grasper" or "both" (the first failure's); else None.
        grasper: two arms: the forceps arm's checks; else None.
        arm_to_arm: two arms: the closest approach (``min_distance_m``, m, its
            ``waypoint`` and ``closest_pair``); else empty.
        all_joint_names: both arms' joints (the trajectory's columns).
    """

    verdict: str
    first_failing_waypoint: int | None
    reason: str | None
    detail: str
    waypoints: list[WaypointCheck]
    summary: dict[str, Any]
    joint_names: tuple[str, ...]
    thresholds: FeasibilityThresholds
    replay: dict[str, Any] = field(default_factory=dict)
    arm: str | None = None
    grasper: ArmReport | None = None
    arm_to_arm: dict[str, Any] = field(default_factory=dict)
    all_joint_names: tuple[str, ...] = ()

    @property
    def feasible(self) -> bool:
        return self.verdict == "feasible"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (two arms: also ``arm``, ``grasper``, ``arm_to_arm``)."""
        out = self._one_arm_dict()
        if self.grasper is not None:
            out["arm"] = self.arm
            out["all_joint_names"] = list(self.all_joint_names)
            out["arm_to_arm"] = self.arm_to_arm
            out["grasper"] = self.grasper.to_dict()
        return out

    def _one_arm_dict(self) -> dict[str, Any]:
        return {
            "verdict": self.verdict,
            "first_failing_waypoint": self.first_failing_waypoint,
            "reason": self.reason,
            "detail": self.detail,
            "joint_names": list(self.joint_names),
            "thresholds": asdict(self.thresholds),
            "summary": self.summary,
            "replay": self.replay,
            "waypoints": [w.to_dict() for w in self.waypoints],
        }


def joint_margins(
    q: NDArray[np.float64], joint_range_rad: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(M, n) distance (rad) of each joint to its nearest limit; negative outside the range.

    Args:
        q: (M, n) float, joint positions, rad (m for a prismatic joint).
        joint_range_rad: (n, 2) float, [low, high] per joint, in the units of q.

    Returns:
        (M, n) float, in the units of q (m for a prismatic joint).
    """
    return np.minimum(q - joint_range_rad[:, 0], joint_range_rad[:, 1] - q)


def limit_reason(scene: RobotScene, joint: int) -> str:
    """The reason for joint ``joint`` (a column of scene.joint_names) at its limit.

    Args:
        scene: the compiled scene (its ``config.kind`` and joint names).
        joint: a column of ``scene.joint_names``.

    Returns:
        ``insertion_limit`` / ``wrist_limit`` for the PSM's insertion / wrist joints, else
        ``joint_limit``.
    """
    if scene.config.kind != "psm":
        return "joint_limit"
    name = scene.joint_names[joint]
    if name.endswith(psm.INSERTION_JOINT):
        return "insertion_limit"
    if name.endswith(psm.WRIST_JOINTS):
        return "wrist_limit"
    return "joint_limit"


def collision_reason(scene: RobotScene, pair: int) -> str:
    """The reason for collision pair ``pair`` (a row of scene.collision_pairs) too close.

    Args:
        scene: the compiled scene.
        pair: a row of ``scene.collision_pairs``.

    Returns:
        ``shaft_tissue_collision`` for a PSM shaft capsule and the tissue, else
        ``collision``.
    """
    if scene.config.kind == "psm":
        geom, other = scene.collision_geom_names[pair]
        if other == "tissue" and "shaft_" in geom:
            return "shaft_tissue_collision"
    return "collision"


def joint_velocities(q: NDArray[np.float64], time_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M, n) backward-difference joint velocity (rad/s); the first waypoint is at rest.

    Args:
        q: (M, n) float, joint positions per waypoint, rad (m for a prismatic joint).
        time_s: (M,) float, the waypoints' times, s.

    Returns:
        (M, n) float, rad/s (m/s for a prismatic joint); row 0 is zero.
    """
    velocity = np.zeros_like(q)
    velocity[1:] = np.diff(q, axis=0) / np.diff(time_s)[:, None]
    return velocity


@dataclass(frozen=True)
class KinematicFigures:
    """Per waypoint (M) and per arm a (index into scene.arms): the kinematic checks.

    Attributes:
        min_distance_m: (A, M) smallest distance of arm a's checked geoms to the
            environment (DISTANCE_CUTOFF_M if none is nearer).
        closest_pair: (A, M) index into scene.collision_pairs of that pair (0 if none).
        sigma_min: (A, M) sigma_min of the arm's site Jacobian (see the module docstring).
        manipulability: (A, M) Yoshikawa's measure of the same Jacobian.
        arm_distance_m: (M,) smallest needle-arm-to-grasper distance (cutoff if none).
        arm_pair: (M,) index into scene.arm_pairs of that pair.
    """

    min_distance_m: NDArray[np.float64]
    closest_pair: NDArray[np.int64]
    sigma_min: NDArray[np.float64]
    manipulability: NDArray[np.float64]
    arm_distance_m: NDArray[np.float64]
    arm_pair: NDArray[np.int64]


def _min_distances(
    model: mujoco.MjModel, data: mujoco.MjData, pairs: NDArray[np.int64]
) -> tuple[float, int]:
    """(smallest mj_geomDistance over ``pairs`` up to DISTANCE_CUTOFF_M, its row index)."""
    best, index = DISTANCE_CUTOFF_M, 0
    if not len(pairs):
        return best, index
    radii = model.geom_rbound[pairs[:, 0]] + model.geom_rbound[pairs[:, 1]]
    centre_gap = np.linalg.norm(data.geom_xpos[pairs[:, 0]] - data.geom_xpos[pairs[:, 1]], axis=1)
    # Bounding spheres (rbound 0 = plane: always checked) cull far pairs.
    fromto = np.empty(6)
    for pair in np.flatnonzero((centre_gap - radii < DISTANCE_CUTOFF_M) | (radii == 0.0)):
        distance = mujoco.mj_geomDistance(
            model, data, int(pairs[pair, 0]), int(pairs[pair, 1]), DISTANCE_CUTOFF_M, fromto)
        if distance < best:
            best, index = distance, int(pair)
    return best, index


def arm_site(scene: RobotScene, arm: str) -> int:
    """The site an arm's IK task drives: needle_centre or grasp_centre.

    Args:
        scene: the compiled scene.
        arm: "needle" or "grasper" (any other name: the needle arm).

    Returns:
        The site id in ``scene.model``.

    Raises:
        ValueError: "grasper" asked of a scene without the second arm.
    """
    if arm == "grasper":
        if scene.grasper is None:
            raise ValueError("the scene has no second arm")
        return scene.grasper.grasp_centre_site
    return scene.needle_centre_site


def kinematic_figures(
    scene: RobotScene, q_rows: NDArray[np.float64], thresholds: FeasibilityThresholds
) -> KinematicFigures:
    """The distances and Jacobian figures of every arm at each row of q (actuated joints).

    Args:
        scene: the compiled scene (the other joints stay at ``home_q``).
        q_rows: (M, n) float, the actuated joints, rad (m for a prismatic joint).
        thresholds: its ``characteristic_length_m`` scales the Jacobians' angular rows.

    Returns:
        The ``KinematicFigures``, (A, M) per arm and waypoint.
    """
    model = scene.model
    data = mujoco.MjData(model)
    arms = scene.arms
    count = len(q_rows)
    min_distance = np.full((len(arms), count), DISTANCE_CUTOFF_M)
    closest = np.zeros((len(arms), count), dtype=np.int64)
    sigma_min = np.empty((len(arms), count))
    manipulability = np.empty((len(arms), count))
    arm_distance = np.full(count, DISTANCE_CUTOFF_M)
    arm_pair = np.zeros(count, dtype=np.int64)
    rows_of = [np.flatnonzero(scene.collision_pair_arm == a) for a in range(len(arms))]
    jac_position = np.empty((3, model.nv))
    jac_rotation = np.empty((3, model.nv))
    qpos = scene.home_q.copy()
    for index, q in enumerate(q_rows):
        qpos[scene.qpos_indices] = q
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for a, arm in enumerate(arms):
            distance, row = _min_distances(model, data, scene.collision_pairs[rows_of[a]])
            min_distance[a, index] = distance
            closest[a, index] = rows_of[a][row] if len(rows_of[a]) else 0
            dofs = scene.dof_indices[scene.arm_columns[arm]]
            mujoco.mj_jacSite(model, data, jac_position, jac_rotation, arm_site(scene, arm))
            jacobian = np.vstack([jac_position[:, dofs],
                                  thresholds.characteristic_length_m * jac_rotation[:, dofs]])
            singular_values = np.linalg.svd(jacobian, compute_uv=False)
            sigma_min[a, index] = singular_values[-1]
            manipulability[a, index] = float(np.prod(singular_values))
        arm_distance[index], arm_pair[index] = _min_distances(model, data, scene.arm_pairs)
    return KinematicFigures(min_distance, closest, sigma_min, manipulability, arm_distance,
                            arm_pair)


def _kinematic_checks(
    scene: RobotScene, trajectory: JointTrajectory, thresholds: FeasibilityThresholds
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Per waypoint, the needle arm: min distance (m), index of the closest pair, sigma_min,
    Yoshikawa w (kinematic_figures' first arm)."""
    figures = kinematic_figures(scene, trajectory.q, thresholds)
    return (figures.min_distance_m[0], figures.closest_pair[0], figures.sigma_min[0],
            figures.manipulability[0])


def _diagnose_ik_failure(
    scene: RobotScene,
    trajectory: JointTrajectory,
    index: int,
    ik_settings: IkSettings,
    arm: str = "needle",
) -> tuple[str, str]:
    """Why did the IK miss ``arm``'s target at waypoint ``index``? Returns (reason, detail).

    A diagnostic IK of both arms' tasks without joint ranges and collisions, from the
    previous waypoint: if ``arm`` does not reach its target there, ``unreachable``; if it
    does with one of its joints out of range, ``joint_limit``; through an obstacle,
    ``collision`` (``arm_collision`` when the other arm is in the way)."""
    frame = scene.frame
    target_position, _ = frame.needle_pose_to_world(
        trajectory.centre_mm[index], trajectory.theta_rad[index]
    )
    target_rotation = frame.needle_rotations_world(trajectory.theta_rad[index])[0]
    grasp = None
    if trajectory.grasp is not None:
        positions, rotation = grasp_targets(scene, trajectory.grasp.centre_mm[index : index + 1])
        grasp = GraspTarget(positions[0], rotation)
    q_start = scene.home_q.copy()
    if index > 0:
        q_start[scene.qpos_indices] = trajectory.q[index - 1]
    free_ik = NeedleIk(scene, ik_settings, enforce_joint_limits=False, avoid_collisions=False)
    solution = free_ik.solve(
        target_position, target_rotation, ik_settings.max_initial_iterations, q_start=q_start,
        grasp=grasp,
    )
    if arm == "grasper" and trajectory.grasp is not None:
        errors = (trajectory.grasp.position_error_m[index],
                  trajectory.grasp.orientation_error_rad[index])
        free_errors = (solution.grasp_position_error_m or 0.0,
                       solution.grasp_orientation_error_rad or 0.0)
        reached = solution.grasp_converged
    else:
        errors = (trajectory.position_error_m[index], trajectory.orientation_error_rad[index])
        free_errors = (solution.position_error_m, solution.orientation_error_rad)
        reached = solution.needle_converged
    missed = f"IK error {errors[0] * 1e3:.3f} mm / {errors[1] * 1e3:.2f} mrad"
    if not reached:
        return "unreachable", (
            f"{missed}; the pose is out of reach even ignoring joint ranges and collisions "
            f"(error {free_errors[0] * 1e3:.1f} mm / {free_errors[1] * 1e3:.1f} mrad)"
        )
    q = solution.q[scene.qpos_indices]
    columns = scene.arm_columns.get(arm, np.arange(len(scene.joint_names)))
    margins = joint_margins(q[None], scene.joint_range_rad)[0]
    worst = int(columns[np.argmin(margins[columns])])
    if margins[worst] < 0.0:
        low, high = scene.joint_range_rad[worst]
        reason = limit_reason(scene, worst)
        unit = "m" if reason == "insertion_limit" else "rad"
        return reason, (
            f"{missed}; {scene.joint_names[worst]} would need {q[worst]:.4f} {unit}, "
            f"range [{low:.4f}, {high:.4f}]"
        )
    figures = kinematic_figures(scene, q[None], FeasibilityThresholds())
    a = scene.arms.index(arm) if arm in scene.arms else 0
    if figures.min_distance_m[a, 0] < 0.0:
        pair = int(figures.closest_pair[a, 0])
        geom, other = scene.collision_geom_names[pair]
        return collision_reason(scene, pair), (
            f"{missed}; reachable only with {geom} {-figures.min_distance_m[a, 0] * 1e3:.1f} mm "
            f"into {other}"
        )
    if len(scene.arm_pairs) and figures.arm_distance_m[0] < 0.0:
        geom, other = scene.arm_pair_names[int(figures.arm_pair[0])]
        return "arm_collision", (
            f"{missed}; reachable only with {geom} {-figures.arm_distance_m[0] * 1e3:.1f} mm "
            f"into {other}"
        )
    return "unreachable", f"{missed}; the IK stalled although a solution within limits exists"


@dataclass(frozen=True)
class _ArmArrays:
    """One arm's measured quantities per waypoint (internal to check_trajectory)."""

    name: str
    columns: NDArray[np.int64]
    reachable: NDArray[np.bool_]
    position_error_m: NDArray[np.float64]
    orientation_error_rad: NDArray[np.float64]
    margins: NDArray[np.float64]  # (M, k)
    velocity_ratio_all: NDArray[np.float64]  # (M, k)
    min_distance_m: NDArray[np.float64]
    closest: NDArray[np.int64]
    sigma_min: NDArray[np.float64]
    manipulability: NDArray[np.float64]
    tracking_error_mm: NDArray[np.float64]
    torque_ratio: NDArray[np.float64]

    @property
    def margin_min(self) -> NDArray[np.float64]:
        return self.margins.min(axis=1)

    @property
    def velocity_ratio(self) -> NDArray[np.float64]:
        return self.velocity_ratio_all.max(axis=1)


def _arm_arrays(
    scene: RobotScene,
    trajectory: JointTrajectory,
    replay: ReplayResult,
    figures: KinematicFigures,
) -> list[_ArmArrays]:
    velocity_all = np.abs(joint_velocities(trajectory.q, trajectory.time_s)) / (
        scene.velocity_limit_rad_s
    )
    margins_all = joint_margins(trajectory.q, scene.joint_range_rad)
    out = []
    for a, arm in enumerate(scene.arms):
        columns = scene.arm_columns[arm]
        if arm == "grasper" and trajectory.grasp is not None:
            g = trajectory.grasp
            reachable = g.converged
            position, orientation = g.position_error_m, g.orientation_error_rad
            tracking = replay.grasp_tracking_error_mm
            if tracking is None:
                tracking = np.zeros(len(trajectory))
        else:
            reachable = (trajectory.converged if trajectory.grasp is None
                         else trajectory.grasp.needle_converged)
            position, orientation = trajectory.position_error_m, trajectory.orientation_error_rad
            tracking = replay.tracking_error_mm
        torque = (replay.torque_ratio if len(scene.arms) == 1
                  else replay.torque_ratio_of(columns))
        out.append(_ArmArrays(
            name=arm, columns=columns, reachable=np.asarray(reachable, dtype=bool),
            position_error_m=position, orientation_error_rad=orientation,
            margins=margins_all[:, columns], velocity_ratio_all=velocity_all[:, columns],
            min_distance_m=figures.min_distance_m[a], closest=figures.closest_pair[a],
            sigma_min=figures.sigma_min[a], manipulability=figures.manipulability[a],
            tracking_error_mm=tracking, torque_ratio=torque))
    return out


def _arm_failures(
    scene: RobotScene, arm: _ArmArrays, arm_distance_m: NDArray[np.float64] | None,
    replay: ReplayResult, thresholds: FeasibilityThresholds,
) -> list[list[str]]:
    """The failed checks of one arm at each waypoint (in REASONS order)."""
    failures = []
    margin_min, velocity_ratio = arm.margin_min, arm.velocity_ratio
    for index in range(len(arm.reachable)):
        failed = []
        if not arm.reachable[index]:
            failed.append("unreachable")  # refined by the diagnosis below if first
        if margin_min[index] < thresholds.min_joint_margin_rad:
            failed.append(limit_reason(scene, int(arm.columns[np.argmin(arm.margins[index])])))
        if arm.min_distance_m[index] < thresholds.min_clearance_m:
            failed.append(collision_reason(scene, int(arm.closest[index])))
        if arm_distance_m is not None and arm_distance_m[index] < thresholds.min_clearance_m:
            failed.append("arm_collision")
        if arm.sigma_min[index] < thresholds.min_singular_value_m:
            failed.append("singular")
        if velocity_ratio[index] > thresholds.max_velocity_ratio:
            failed.append("velocity")
        if arm.torque_ratio[index] > thresholds.max_torque_ratio:
            failed.append("force")
        failures.append(failed)
    return failures


def _arm_summary(arm: _ArmArrays, trajectory: JointTrajectory, replay: ReplayResult,
                 names: tuple[str, ...]) -> dict[str, Any]:
    arm_names = [names[c] for c in arm.columns]
    limits = replay.torque_limit_nm[arm.columns]
    return {
        "waypoints": len(trajectory),
        "max_position_error_m": float(arm.position_error_m.max()),
        "max_orientation_error_rad": float(arm.orientation_error_rad.max()),
        "max_ik_iterations_after_first": int(trajectory.ik_iterations[1:].max(initial=0)),
        "initial_ik_iterations": int(trajectory.ik_iterations[0]),
        "min_joint_margin_rad": dict(zip(arm_names, arm.margins.min(axis=0).tolist(),
                                         strict=True)),
        "max_velocity_ratio": dict(zip(arm_names, arm.velocity_ratio_all.max(axis=0).tolist(),
                                       strict=True)),
        "min_distance_m": float(arm.min_distance_m.min()),
        "min_singular_value_m": float(arm.sigma_min.min()),
        "min_manipulability": float(arm.manipulability.min()),
        "max_tracking_error_mm": float(arm.tracking_error_mm.max()),
        "max_torque_ratio": float(arm.torque_ratio.max()),
        "max_torque_ratio_per_joint": dict(zip(
            arm_names, (replay.max_torque_nm[arm.columns] / limits).tolist(), strict=True)),
    }


def check_trajectory(
    scene: RobotScene,
    trajectory: JointTrajectory,
    replay: ReplayResult,
    ik_settings: IkSettings | None = None,
    thresholds: FeasibilityThresholds | None = None,
) -> FeasibilityReport:
    """Run the checks of the module docstring on an IK trajectory and its replay, for
    every arm of the scene (and between the two arms).

    Args:
        scene: the scene the trajectory was solved on.
        trajectory: the IK trajectory (``solve_stitch_ik``).
        replay: its dynamic replay (``replay_trajectory``).
        ik_settings: the settings of the diagnostic IK for an unreachable waypoint (None:
            ``IkSettings()``).
        thresholds: pass/fail thresholds (None: ``FeasibilityThresholds()``).

    Returns:
        The ``FeasibilityReport``.
    """
    ik_settings = ik_settings or IkSettings()
    thresholds = thresholds or FeasibilityThresholds()
    names = scene.joint_names
    figures = kinematic_figures(scene, trajectory.q, thresholds)
    arms = _arm_arrays(scene, trajectory, replay, figures)
    two = len(arms) > 1
    arm_distance = figures.arm_distance_m if two else None
    failures = [_arm_failures(scene, arm, arm_distance, replay, thresholds) for arm in arms]
    pair_names = scene.collision_geom_names

    first: int | None = None
    first_arm: str | None = None
    reason: str | None = None
    detail = "all waypoints pass"
    for index in range(len(trajectory)):
        failing = [(min(f[index], key=REASONS.index), a) for a, f in enumerate(failures)
                   if f[index]]
        if not failing:
            continue
        first = index
        reason, a = min(failing, key=lambda item: (REASONS.index(item[0]), item[1]))
        arm = arms[a]
        first_arm = "both" if reason == "arm_collision" else arm.name
        if reason == "unreachable":
            reason, detail = _diagnose_ik_failure(scene, trajectory, index, ik_settings, arm.name)
            failed = failures[a][index]
            failures[a][index] = sorted(set(failed) - {"unreachable"} | {reason},
                                        key=REASONS.index)
            if reason == "arm_collision":
                first_arm = "both"
        else:
            detail = _describe(reason, index, trajectory, scene, arm, figures, replay,
                               thresholds)
        break

    def checks_of(a: int) -> list[WaypointCheck]:
        arm = arms[a]
        return [
            WaypointCheck(
                index=i,
                step=float(trajectory.step[i]),
                time_s=float(trajectory.time_s[i]),
                theta_rad=float(trajectory.theta_rad[i]),
                reachable=bool(arm.reachable[i]),
                position_error_m=float(arm.position_error_m[i]),
                orientation_error_rad=float(arm.orientation_error_rad[i]),
                ik_iterations=int(trajectory.ik_iterations[i]),
                joint_margin_rad=float(arm.margin_min[i]),
                nearest_limit_joint=names[int(arm.columns[np.argmin(arm.margins[i])])],
                velocity_ratio=float(arm.velocity_ratio[i]),
                fastest_joint=names[int(arm.columns[np.argmax(arm.velocity_ratio_all[i])])],
                min_distance_m=float(arm.min_distance_m[i]),
                closest_pair=pair_names[int(arm.closest[i])] if pair_names else ("", ""),
                min_singular_value_m=float(arm.sigma_min[i]),
                manipulability=float(arm.manipulability[i]),
                tracking_error_mm=float(arm.tracking_error_mm[i]),
                torque_ratio=float(arm.torque_ratio[i]),
                failures=tuple(failures[a][i]),
                arm_distance_m=float(figures.arm_distance_m[i]) if two else None,
                arm_pair=scene.arm_pair_names[int(figures.arm_pair[i])] if two else None,
            )
            for i in range(len(trajectory))
        ]

    summary = _arm_summary(arms[0], trajectory, replay, names)
    if not two:
        # one arm: today's figures over all (= its) joints
        summary.pop("max_torque_ratio_per_joint")
    grasper = None
    arm_to_arm: dict[str, Any] = {}
    if two:
        grasper = ArmReport(tuple(names[c] for c in arms[1].columns), checks_of(1),
                            _arm_summary(arms[1], trajectory, replay, names))
        worst = int(np.argmin(figures.arm_distance_m))
        arm_to_arm = {"min_distance_m": float(figures.arm_distance_m[worst]),
                      "waypoint": worst,
                      "closest_pair": list(scene.arm_pair_names[int(figures.arm_pair[worst])])}
        summary["min_arm_distance_m"] = arm_to_arm["min_distance_m"]
    if scene.config.kind == "psm":
        _add_port_distances(scene, trajectory, summary, grasper)
    return FeasibilityReport(
        verdict="feasible" if first is None else "infeasible",
        first_failing_waypoint=first,
        reason=reason,
        detail=detail,
        waypoints=checks_of(0),
        summary=summary,
        joint_names=names if not two else tuple(names[c] for c in arms[0].columns),
        thresholds=thresholds,
        replay=replay.to_dict(),
        arm=first_arm if two else None,
        grasper=grasper,
        arm_to_arm=arm_to_arm,
        all_joint_names=names,
    )


def _add_port_distances(scene: RobotScene, trajectory: JointTrajectory,
                        summary: dict[str, Any], grasper: ArmReport | None) -> None:
    """PSM: the smallest and largest port-to-site distance (mm) over the waypoints."""
    from stitchsim.robot.psm_scene import port_sites

    data = mujoco.MjData(scene.model)
    mujoco.mj_kinematics(scene.model, data)
    ports = port_sites(scene)
    needle = np.linalg.norm(trajectory.needle_centre_world_m - data.site_xpos[ports["needle"]],
                            axis=1) * 1e3
    summary["port_to_needle_mm"] = {"min": float(needle.min()), "max": float(needle.max())}
    if grasper is not None and trajectory.grasp is not None:
        grasp = np.linalg.norm(
            trajectory.grasp.centre_world_m - data.site_xpos[ports["grasper"]], axis=1) * 1e3
        grasper.summary["port_to_grasp_mm"] = {"min": float(grasp.min()),
                                               "max": float(grasp.max())}


def _describe(
    reason: str,
    index: int,
    trajectory: JointTrajectory,
    scene: RobotScene,
    arm: _ArmArrays,
    figures: KinematicFigures,
    replay: ReplayResult,
    thresholds: FeasibilityThresholds,
) -> str:
    names = scene.joint_names
    if reason in ("joint_limit", "insertion_limit", "wrist_limit"):
        joint = int(arm.columns[np.argmin(arm.margins[index])])
        low, high = scene.joint_range_rad[joint]
        unit = "m" if reason == "insertion_limit" else "rad"
        return (
            f"{names[joint]} = {trajectory.q[index, joint]:.4f} {unit} is "
            f"{arm.margins[index].min():.4f} {unit} from its range [{low:.4f}, {high:.4f}]"
        )
    if reason in ("collision", "shaft_tissue_collision"):
        geom, other = scene.collision_geom_names[int(arm.closest[index])]
        return f"{geom} is {arm.min_distance_m[index] * 1e3:.1f} mm from {other}"
    if reason == "arm_collision":
        geom, other = scene.arm_pair_names[int(figures.arm_pair[index])]
        distance = figures.arm_distance_m[index] * 1e3
        return (f"{geom} (needle arm) is {'into' if distance < 0 else 'at'} {other} "
                f"(grasper): distance {distance:.1f} mm")
    if reason == "singular":
        return (
            f"sigma_min(J) = {arm.sigma_min[index]:.4f} m/rad < "
            f"{thresholds.min_singular_value_m:g} m/rad"
        )
    if reason == "velocity":
        joint = int(arm.columns[np.argmax(arm.velocity_ratio_all[index])])
        return (
            f"{names[joint]} needs "
            f"{arm.velocity_ratio[index] * scene.velocity_limit_rad_s[joint]:.3f} "
            f"rad/s, limit {scene.velocity_limit_rad_s[joint]:.3f} rad/s "
            f"(step_time_s = {trajectory.step_time_s:g})"
        )
    columns = arm.columns
    ratios = replay.torque_nm[index, columns] / replay.torque_limit_nm[columns]
    joint = int(columns[np.argmax(ratios)])
    return (
        f"{names[joint]} needs {replay.torque_nm[index, joint]:.2f} N m, "
        f"limit {replay.torque_limit_nm[joint]:.2f} N m"
    )


def feasibility_scene(
    stitch: Stitch,
    block: TissueBlock,
    config: RobotConfig | None = None,
    needle: NeedleGeometry | None = None,
) -> RobotScene:
    """The scene check_feasibility builds for a stitch: its direction, the close-up camera on
    its first centre, ``needle`` (default: the SH needle's arc and wire at the stitch's
    radius), and the second arm with the forceps when the stitch has a grasp.

    Args:
        stitch: the needle poses (tissue plane, mm and rad).
        block: the tissue block's size (mm).
        config: the robot (None: ``RobotConfig()``).
        needle: the needle the driver holds (None: see above).

    Returns:
        The compiled ``RobotScene``.

    Raises:
        InputError: a bad arm placement or arm file (``build_scene``).
    """
    return build_scene(
        block,
        config or RobotConfig(),
        direction=stitch.direction,
        bite_point_mm=tuple(stitch.centre_mm[0]),
        needle=needle or NeedleGeometry(radius_mm=stitch.radius_mm),
        grasp_width_mm=stitch.grasp_width_mm if stitch.has_grasp else None,
    )


def check_feasibility(
    stitch: Stitch,
    block: TissueBlock,
    config: RobotConfig | None = None,
    ik_settings: IkSettings | None = None,
    thresholds: FeasibilityThresholds | None = None,
    replay_settings: ReplaySettings | None = None,
    needle: NeedleGeometry | None = None,
    scene: RobotScene | None = None,
) -> tuple[FeasibilityReport, JointTrajectory]:
    """Build the scene, solve the IK, replay it and check every waypoint.

    Args:
        stitch: the needle poses per insertion step (tissue plane, mm and rad), with the
            tissue loads for the replay where it has them.
        block: the tissue block's size (mm).
        config: the robot (None: ``RobotConfig()``).
        ik_settings: IK tolerances and weights (None: ``IkSettings()``).
        thresholds: pass/fail thresholds (None: ``FeasibilityThresholds()``).
        replay_settings: the replay's settings (None: ``ReplaySettings()``).
        needle: the needle the driver holds (None: the SH needle at the stitch's radius).
        scene: an already built scene to check on (e.g. from feasibility_scene or
            build_scenario_scene, to write it out afterwards); then ``block``, ``config``
            and ``needle`` are not used. Its needle's radius must be the stitch's.

    Returns:
        (the ``FeasibilityReport``, the IK's ``JointTrajectory``).

    Raises:
        InputError: a bad arm placement or arm file (building the scene).
        ValueError: the stitch's direction, needle radius or grasp does not match
            ``scene``.
    """
    if scene is None:
        scene = feasibility_scene(stitch, block, config, needle)
    trajectory = solve_stitch_ik(scene, stitch, ik_settings)
    replay = replay_trajectory(scene, trajectory, stitch, replay_settings)
    report = check_trajectory(scene, trajectory, replay, ik_settings, thresholds)
    return report, trajectory


def result_scene(result, config: RobotConfig | None = None) -> RobotScene:
    """The scene check_result_feasibility checks a result on: the result's scenario (block,
    needle, bite), the stitch's direction, ``config`` (None: the scenario's [robot]), and
    the second arm when the result's plan has a grasp (``result.path.grasp``).

    Args:
        result: an ``InsertionResult``.
        config: the robot (None: the scenario's ``[robot]``, else ``RobotConfig()``).

    Returns:
        The compiled ``RobotScene``.
    """
    from stitchsim.robot.stitch import stitch_from_result

    stitch = stitch_from_result(result)
    return build_scenario_scene(
        result.scenario,
        config,
        direction=stitch.direction,
        bite_point_mm=tuple(stitch.centre_mm[0]),
        grasp_width_mm=stitch.grasp_width_mm if stitch.has_grasp else None,
    )


def check_result_feasibility(
    result, config: RobotConfig | None = None, scene: RobotScene | None = None
) -> tuple[FeasibilityReport, JointTrajectory]:
    """check_feasibility of an insertion result's executed path (every pose the needle
    went through, ``along_path``: the creep poses a later step replaced included; with the
    needle loads for the replay) on result_scene(result, config), or on ``scene`` if
    given.

    Args:
        result: an ``InsertionResult``.
        config: the robot where ``scene`` is None (None: the scenario's ``[robot]``).
        scene: the scene to check on (None: ``result_scene(result, config)``).

    Returns:
        (the ``FeasibilityReport``, the IK's ``JointTrajectory``).
    """
    from stitchsim.robot.stitch import along_path, stitch_from_result

    stitch = along_path(stitch_from_result(result, with_loads=True), result.path)
    scene = scene or result_scene(result, config)
    return check_feasibility(stitch, scene.block, scene.config, scene=scene)


def feasibility_from_arrays(
    theta_rad: ArrayLike,
    centre_mm: ArrayLike,
    tissue_size_mm: tuple[float, float, float],
    config: RobotConfig | None = None,
    needle_force_N: ArrayLike | None = None,
    needle_moment_Nmm: ArrayLike | None = None,
    needle: NeedleGeometry | None = None,
) -> FeasibilityReport:
    """check_feasibility from the insertion simulation's arrays and (W, H, thickness) in mm.

    Args:
        theta_rad: (N+1,) float, the needle tip angle per step, tissue plane, rad.
        centre_mm: (N+1, 2) float, the needle centre per step, tissue plane, mm.
        tissue_size_mm: (W, H, thickness) of the block, mm.
        config: the robot (None: ``RobotConfig()``).
        needle_force_N: (N+1, 2) float, force of the tissue on the needle, tissue plane, N;
            None: no load in the replay.
        needle_moment_Nmm: (N+1,) float, moment of the tissue on the needle about its
            centre and n_t, N mm; None: no moment.
        needle: the needle (None: the SH needle); its radius is the stitch's.

    Returns:
        The ``FeasibilityReport``.

    Raises:
        InputError: arrays of the wrong shape or not finite (``Stitch``).
    """
    needle = needle or NeedleGeometry()
    stitch = Stitch(
        np.asarray(theta_rad, dtype=float),
        np.asarray(centre_mm, dtype=float),
        None if needle_force_N is None else np.asarray(needle_force_N, dtype=float),
        None if needle_moment_Nmm is None else np.asarray(needle_moment_Nmm, dtype=float),
        radius_mm=needle.radius_mm,
    )
    report, _ = check_feasibility(stitch, TissueBlock(*tissue_size_mm), config, needle=needle)
    return report


def _summary_lines(summary: dict[str, Any], thresholds: FeasibilityThresholds,
                   who: str) -> list[str]:
    margins = summary["min_joint_margin_rad"]
    velocity = summary["max_velocity_ratio"]
    port = []
    for key, site in (("port_to_needle_mm", "needle centre"), ("port_to_grasp_mm", "grasp")):
        if key in summary:
            port.append(f"  {who}port to {site}: {summary[key]['min']:.1f} - "
                        f"{summary[key]['max']:.1f} mm")

    def margin(name: str, value: float) -> str:
        if name.endswith(psm.INSERTION_JOINT):
            return f"{name} {value * 1e3:.1f} mm"
        return f"{name} {value:.3f}"

    return port + [
        f"  {who}worst IK error: {summary['max_position_error_m'] * 1e3:.4f} mm, "
        f"{summary['max_orientation_error_rad'] * 1e3:.4f} mrad",
        f"  {who}min joint-limit margin (rad): "
        + ", ".join(margin(name, value) for name, value in margins.items()),
        f"  {who}max joint speed / limit: "
        + ", ".join(f"{name} {value:.2f}" for name, value in velocity.items()),
        f"  {who}min clearance arm-environment: {summary['min_distance_m'] * 1e3:.1f} mm",
        f"  {who}min sigma(J) {summary['min_singular_value_m']:.4f} m/rad "
        f"(threshold {thresholds.min_singular_value_m:g}), "
        f"min Yoshikawa {summary['min_manipulability']:.2e}",
        f"  {who}replay: max tracking error {summary['max_tracking_error_mm']:.3f} mm, "
        f"max torque / limit {summary['max_torque_ratio']:.2f}",
    ]


def feasibility_report_lines(report: FeasibilityReport) -> list[str]:
    """Human-readable summary, one line per item (two arms: each line says which arm).

    Args:
        report: a ``FeasibilityReport``.

    Returns:
        The lines, without line ends.
    """
    summary = report.summary
    lines = [f"robot feasibility: {report.verdict.upper()}"]
    if report.first_failing_waypoint is not None:
        check = report.waypoints[report.first_failing_waypoint]
        arm = "" if report.arm is None else (
            "both arms: " if report.arm == "both" else f"{report.arm} arm: ")
        lines.append(
            f"  first failure: waypoint {check.index} (insertion step {check.step:.1f}, "
            f"theta {check.theta_rad:.3f} rad): {arm}{report.reason}: {report.detail}"
        )
    lines.append(
        f"  waypoints: {summary['waypoints']}, IK iterations: first "
        f"{summary['initial_ik_iterations']}, then at most "
        f"{summary['max_ik_iterations_after_first']}"
    )
    if report.grasper is None:
        return lines + _summary_lines(summary, report.thresholds, "")
    lines += _summary_lines(summary, report.thresholds, "needle arm: ")
    lines += _summary_lines(report.grasper.summary, report.thresholds, "grasper arm: ")
    pair = report.arm_to_arm.get("closest_pair", ["", ""])
    lines.append(
        f"  min clearance arm-arm: {report.arm_to_arm['min_distance_m'] * 1e3:.1f} mm "
        f"({pair[0]} - {pair[1]}, waypoint {report.arm_to_arm['waypoint']})"
    )
    return lines
