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
``collision``    an arm geom (links, adapter, proximal shaft) is closer than
                 ``min_clearance_m`` to the table, the tissue or the clamp (the IK keeps
                 5 mm where it can), or the diagnostic IK reaches the pose only through a
                 collision.
``singular``     sigma_min(J) < ``min_singular_value_m``, J = [J_v; l J_w] the 6 x n Jacobian
                 of the needle_centre site with its angular rows scaled by the length
                 l = ``characteristic_length_m`` (0.1 m) so that both blocks are in m/rad.
                 Yoshikawa's measure w = sqrt(det(J J^T)) = prod(sigma_i) is reported too.
``velocity``     max_j |dq_j/dt| / dq_max_j > 1 at the stitch's speed, dq/dt the backward
                 difference of the waypoints over their time step (waypoint 0: at rest).
``force``        max_j |tau_j| / tau_max_j > 1 in the dynamic replay (stitchsim.robot.replay)
                 over the steps leading to the waypoint.

The verdict is ``feasible`` if no waypoint fails; otherwise ``infeasible`` with the first
failing waypoint and its reason.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from stitchsim.robot.config import RobotConfig
from stitchsim.robot.ik import IkSettings, NeedleIk, solve_stitch_ik
from stitchsim.robot.replay import ReplayResult, ReplaySettings, replay_trajectory
from stitchsim.robot.scene import (
    NeedleGeometry,
    RobotScene,
    TissueBlock,
    build_scenario_scene,
    build_scene,
)
from stitchsim.robot.stitch import Stitch
from stitchsim.robot.trajectory import JointTrajectory

REASONS = ("unreachable", "joint_limit", "collision", "singular", "velocity", "force")
"""Failure reasons, in the order of precedence at one waypoint."""

DISTANCE_CUTOFF_M = 0.2
"""Geom distances are computed up to this value; larger ones are reported as the cutoff."""


@dataclass(frozen=True)
class FeasibilityThresholds:
    """Pass/fail thresholds (units in the names)."""

    min_joint_margin_rad: float = 0.01
    min_clearance_m: float = 0.0
    min_singular_value_m: float = 0.01
    characteristic_length_m: float = 0.1
    max_velocity_ratio: float = 1.0
    max_torque_ratio: float = 1.0


@dataclass(frozen=True)
class WaypointCheck:
    """Every check at one waypoint (lengths in the names' units)."""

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

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["closest_pair"] = list(self.closest_pair)
        out["failures"] = list(self.failures)
        return out


@dataclass(frozen=True)
class FeasibilityReport:
    """Verdict, first failure, per-waypoint checks and whole-stitch extremes."""

    verdict: str
    first_failing_waypoint: int | None
    reason: str | None
    detail: str
    waypoints: list[WaypointCheck]
    summary: dict[str, Any]
    joint_names: tuple[str, ...]
    thresholds: FeasibilityThresholds
    replay: dict[str, Any] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return self.verdict == "feasible"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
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
    """(M, n) distance (rad) of each joint to its nearest limit; negative outside the range."""
    return np.minimum(q - joint_range_rad[:, 0], joint_range_rad[:, 1] - q)


def joint_velocities(q: NDArray[np.float64], time_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M, n) backward-difference joint velocity (rad/s); the first waypoint is at rest."""
    velocity = np.zeros_like(q)
    velocity[1:] = np.diff(q, axis=0) / np.diff(time_s)[:, None]
    return velocity


def _kinematic_checks(
    scene: RobotScene, trajectory: JointTrajectory, thresholds: FeasibilityThresholds
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Per waypoint: min distance (m), index of the closest pair, sigma_min, Yoshikawa w."""
    model = scene.model
    data = mujoco.MjData(model)
    pairs = scene.collision_pairs
    radii = model.geom_rbound[pairs[:, 0]] + model.geom_rbound[pairs[:, 1]]
    count = len(trajectory)
    min_distance = np.full(count, DISTANCE_CUTOFF_M)
    closest = np.zeros(count, dtype=np.int64)
    sigma_min = np.empty(count)
    manipulability = np.empty(count)
    jac_position = np.empty((3, model.nv))
    jac_rotation = np.empty((3, model.nv))
    fromto = np.empty(6)
    qpos = scene.home_q.copy()
    for index, q in enumerate(trajectory.q):
        qpos[scene.qpos_indices] = q
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        if len(pairs):
            centre_gap = np.linalg.norm(
                data.geom_xpos[pairs[:, 0]] - data.geom_xpos[pairs[:, 1]], axis=1
            )
            # Bounding spheres (rbound 0 = plane: always checked) cull far pairs.
            candidates = np.flatnonzero((centre_gap - radii < DISTANCE_CUTOFF_M) | (radii == 0.0))
            for pair in candidates:
                distance = mujoco.mj_geomDistance(
                    model,
                    data,
                    int(pairs[pair, 0]),
                    int(pairs[pair, 1]),
                    DISTANCE_CUTOFF_M,
                    fromto,
                )
                if distance < min_distance[index]:
                    min_distance[index] = distance
                    closest[index] = pair
        mujoco.mj_jacSite(model, data, jac_position, jac_rotation, scene.needle_centre_site)
        jacobian = np.vstack(
            [
                jac_position[:, scene.dof_indices],
                thresholds.characteristic_length_m * jac_rotation[:, scene.dof_indices],
            ]
        )
        singular_values = np.linalg.svd(jacobian, compute_uv=False)
        sigma_min[index] = singular_values[-1]
        manipulability[index] = float(np.prod(singular_values))
    return min_distance, closest, sigma_min, manipulability


def _diagnose_ik_failure(
    scene: RobotScene,
    trajectory: JointTrajectory,
    index: int,
    ik_settings: IkSettings,
) -> tuple[str, str]:
    """Why did the IK miss waypoint ``index``? Returns (reason, detail)."""
    frame = scene.frame
    target_position, _ = frame.needle_pose_to_world(
        trajectory.centre_mm[index], trajectory.theta_rad[index]
    )
    target_rotation = frame.needle_rotations_world(trajectory.theta_rad[index])[0]
    q_start = scene.home_q.copy()
    if index > 0:
        q_start[scene.qpos_indices] = trajectory.q[index - 1]
    free_ik = NeedleIk(scene, ik_settings, enforce_joint_limits=False, avoid_collisions=False)
    solution = free_ik.solve(
        target_position, target_rotation, ik_settings.max_initial_iterations, q_start=q_start
    )
    missed = (
        f"IK error {trajectory.position_error_m[index] * 1e3:.3f} mm / "
        f"{trajectory.orientation_error_rad[index] * 1e3:.2f} mrad"
    )
    if not solution.converged:
        return "unreachable", (
            f"{missed}; the pose is out of reach even ignoring joint ranges and collisions "
            f"(error {solution.position_error_m * 1e3:.1f} mm / "
            f"{solution.orientation_error_rad * 1e3:.1f} mrad)"
        )
    q = solution.q[scene.qpos_indices]
    margins = joint_margins(q[None], scene.joint_range_rad)[0]
    worst = int(np.argmin(margins))
    if margins[worst] < 0.0:
        low, high = scene.joint_range_rad[worst]
        return "joint_limit", (
            f"{missed}; {scene.joint_names[worst]} would need {q[worst]:.4f} rad, "
            f"range [{low:.4f}, {high:.4f}]"
        )
    probe = JointTrajectory(
        joint_names=trajectory.joint_names,
        step_time_s=trajectory.step_time_s,
        step=trajectory.step[index : index + 1],
        time_s=trajectory.time_s[index : index + 1],
        theta_rad=trajectory.theta_rad[index : index + 1],
        centre_mm=trajectory.centre_mm[index : index + 1],
        q=q[None],
        needle_centre_world_m=trajectory.needle_centre_world_m[index : index + 1],
        needle_quat_world=trajectory.needle_quat_world[index : index + 1],
        ik_iterations=trajectory.ik_iterations[index : index + 1],
        position_error_m=trajectory.position_error_m[index : index + 1],
        orientation_error_rad=trajectory.orientation_error_rad[index : index + 1],
        converged=trajectory.converged[index : index + 1],
        needle_tip_world_m=None,
    )
    distance, closest, _, _ = _kinematic_checks(scene, probe, FeasibilityThresholds())
    if distance[0] < 0.0:
        arm, other = scene.collision_geom_names[int(closest[0])]
        return "collision", (
            f"{missed}; reachable only with {arm} {-distance[0] * 1e3:.1f} mm into {other}"
        )
    return "unreachable", f"{missed}; the IK stalled although a solution within limits exists"


def check_trajectory(
    scene: RobotScene,
    trajectory: JointTrajectory,
    replay: ReplayResult,
    ik_settings: IkSettings | None = None,
    thresholds: FeasibilityThresholds | None = None,
) -> FeasibilityReport:
    """Run the checks of the module docstring on an IK trajectory and its replay."""
    ik_settings = ik_settings or IkSettings()
    thresholds = thresholds or FeasibilityThresholds()
    names = scene.joint_names
    margins = joint_margins(trajectory.q, scene.joint_range_rad)
    margin_min = margins.min(axis=1)
    margin_joint = margins.argmin(axis=1)
    velocity_ratio_all = np.abs(joint_velocities(trajectory.q, trajectory.time_s)) / (
        scene.velocity_limit_rad_s
    )
    velocity_ratio = velocity_ratio_all.max(axis=1)
    fastest = velocity_ratio_all.argmax(axis=1)
    min_distance, closest, sigma_min, manipulability = _kinematic_checks(
        scene, trajectory, thresholds
    )
    pair_names = scene.collision_geom_names

    failures_per_waypoint: list[tuple[str, ...]] = []
    for index in range(len(trajectory)):
        failed = []
        if not trajectory.converged[index]:
            failed.append("unreachable")  # refined by the diagnosis below if first
        if margin_min[index] < thresholds.min_joint_margin_rad:
            failed.append("joint_limit")
        if min_distance[index] < thresholds.min_clearance_m:
            failed.append("collision")
        if sigma_min[index] < thresholds.min_singular_value_m:
            failed.append("singular")
        if velocity_ratio[index] > thresholds.max_velocity_ratio:
            failed.append("velocity")
        if replay.torque_ratio[index] > thresholds.max_torque_ratio:
            failed.append("force")
        failures_per_waypoint.append(tuple(failed))

    failing = [i for i, failed in enumerate(failures_per_waypoint) if failed]
    first = failing[0] if failing else None
    reason: str | None = None
    detail = "all waypoints pass"
    if first is not None:
        failed = failures_per_waypoint[first]
        reason = min(failed, key=REASONS.index)
        if reason == "unreachable":
            reason, detail = _diagnose_ik_failure(scene, trajectory, first, ik_settings)
            failures_per_waypoint[first] = tuple(
                sorted(set(failed) - {"unreachable"} | {reason}, key=REASONS.index)
            )
        else:
            detail = _describe(
                reason,
                first,
                trajectory,
                scene,
                margins,
                margin_joint,
                velocity_ratio,
                fastest,
                min_distance,
                closest,
                sigma_min,
                replay,
                thresholds,
            )

    checks = [
        WaypointCheck(
            index=i,
            step=float(trajectory.step[i]),
            time_s=float(trajectory.time_s[i]),
            theta_rad=float(trajectory.theta_rad[i]),
            reachable=bool(trajectory.converged[i]),
            position_error_m=float(trajectory.position_error_m[i]),
            orientation_error_rad=float(trajectory.orientation_error_rad[i]),
            ik_iterations=int(trajectory.ik_iterations[i]),
            joint_margin_rad=float(margin_min[i]),
            nearest_limit_joint=names[int(margin_joint[i])],
            velocity_ratio=float(velocity_ratio[i]),
            fastest_joint=names[int(fastest[i])],
            min_distance_m=float(min_distance[i]),
            closest_pair=pair_names[int(closest[i])] if pair_names else ("", ""),
            min_singular_value_m=float(sigma_min[i]),
            manipulability=float(manipulability[i]),
            tracking_error_mm=float(replay.tracking_error_mm[i]),
            torque_ratio=float(replay.torque_ratio[i]),
            failures=failures_per_waypoint[i],
        )
        for i in range(len(trajectory))
    ]
    per_joint_margin = margins.min(axis=0)
    summary = {
        "waypoints": len(trajectory),
        "max_position_error_m": float(trajectory.position_error_m.max()),
        "max_orientation_error_rad": float(trajectory.orientation_error_rad.max()),
        "max_ik_iterations_after_first": int(trajectory.ik_iterations[1:].max(initial=0)),
        "initial_ik_iterations": int(trajectory.ik_iterations[0]),
        "min_joint_margin_rad": dict(zip(names, per_joint_margin.tolist(), strict=True)),
        "max_velocity_ratio": dict(
            zip(names, velocity_ratio_all.max(axis=0).tolist(), strict=True)
        ),
        "min_distance_m": float(min_distance.min()),
        "min_singular_value_m": float(sigma_min.min()),
        "min_manipulability": float(manipulability.min()),
        "max_tracking_error_mm": float(replay.tracking_error_mm.max()),
        "max_torque_ratio": float(replay.torque_ratio.max()),
    }
    return FeasibilityReport(
        verdict="feasible" if first is None else "infeasible",
        first_failing_waypoint=first,
        reason=reason,
        detail=detail,
        waypoints=checks,
        summary=summary,
        joint_names=names,
        thresholds=thresholds,
        replay=replay.to_dict(),
    )


def _describe(
    reason: str,
    index: int,
    trajectory: JointTrajectory,
    scene: RobotScene,
    margins: NDArray[np.float64],
    margin_joint: NDArray[np.int64],
    velocity_ratio: NDArray[np.float64],
    fastest: NDArray[np.int64],
    min_distance: NDArray[np.float64],
    closest: NDArray[np.int64],
    sigma_min: NDArray[np.float64],
    replay: ReplayResult,
    thresholds: FeasibilityThresholds,
) -> str:
    names = scene.joint_names
    if reason == "joint_limit":
        joint = int(margin_joint[index])
        low, high = scene.joint_range_rad[joint]
        return (
            f"{names[joint]} = {trajectory.q[index, joint]:.4f} rad is "
            f"{margins[index, joint]:.4f} rad from its range [{low:.4f}, {high:.4f}]"
        )
    if reason == "collision":
        arm, other = scene.collision_geom_names[int(closest[index])]
        return f"{arm} is {min_distance[index] * 1e3:.1f} mm from {other}"
    if reason == "singular":
        return (
            f"sigma_min(J) = {sigma_min[index]:.4f} m/rad < "
            f"{thresholds.min_singular_value_m:g} m/rad"
        )
    if reason == "velocity":
        joint = int(fastest[index])
        return (
            f"{names[joint]} needs {velocity_ratio[index] * scene.velocity_limit_rad_s[joint]:.3f} "
            f"rad/s, limit {scene.velocity_limit_rad_s[joint]:.3f} rad/s "
            f"(step_time_s = {trajectory.step_time_s:g})"
        )
    joint = int(np.argmax(replay.torque_nm[index] / replay.torque_limit_nm))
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
    its first centre, and ``needle`` (default: the SH needle's arc and wire at the stitch's
    radius)."""
    return build_scene(
        block,
        config or RobotConfig(),
        direction=stitch.direction,
        bite_point_mm=tuple(stitch.centre_mm[0]),
        needle=needle or NeedleGeometry(radius_mm=stitch.radius_mm),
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

    ``scene``: an already built scene to check on (e.g. from feasibility_scene or
    build_scenario_scene, to write it out afterwards); then ``block``, ``config`` and
    ``needle`` are not used. Its needle's radius must be the stitch's.
    """
    if scene is None:
        scene = feasibility_scene(stitch, block, config, needle)
    trajectory = solve_stitch_ik(scene, stitch, ik_settings)
    replay = replay_trajectory(scene, trajectory, stitch, replay_settings)
    report = check_trajectory(scene, trajectory, replay, ik_settings, thresholds)
    return report, trajectory


def result_scene(result, config: RobotConfig | None = None) -> RobotScene:
    """The scene check_result_feasibility checks a result on: the result's scenario (block,
    needle, bite), the stitch's direction, ``config`` (None: the scenario's [robot])."""
    from stitchsim.robot.stitch import stitch_from_result

    stitch = stitch_from_result(result)
    return build_scenario_scene(
        result.scenario,
        config,
        direction=stitch.direction,
        bite_point_mm=tuple(stitch.centre_mm[0]),
    )


def check_result_feasibility(
    result, config: RobotConfig | None = None, scene: RobotScene | None = None
) -> tuple[FeasibilityReport, JointTrajectory]:
    """check_feasibility of an insertion result's stitch (with its needle loads for the
    replay) on result_scene(result, config), or on ``scene`` if given."""
    from stitchsim.robot.stitch import stitch_from_result

    stitch = stitch_from_result(result, with_loads=True)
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
    """check_feasibility from the insertion simulation's arrays and (W, H, thickness) in mm;
    ``needle`` default: the SH needle."""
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


def feasibility_report_lines(report: FeasibilityReport) -> list[str]:
    """Human-readable summary, one line per item."""
    summary = report.summary
    lines = [f"robot feasibility: {report.verdict.upper()}"]
    if report.first_failing_waypoint is not None:
        check = report.waypoints[report.first_failing_waypoint]
        lines.append(
            f"  first failure: waypoint {check.index} (insertion step {check.step:.1f}, "
            f"theta {check.theta_rad:.3f} rad): {report.reason}: {report.detail}"
        )
    margins = summary["min_joint_margin_rad"]
    velocity = summary["max_velocity_ratio"]
    lines += [
        f"  waypoints: {summary['waypoints']}, IK iterations: first "
        f"{summary['initial_ik_iterations']}, then at most "
        f"{summary['max_ik_iterations_after_first']}",
        f"  worst IK error: {summary['max_position_error_m'] * 1e3:.4f} mm, "
        f"{summary['max_orientation_error_rad'] * 1e3:.4f} mrad",
        "  min joint-limit margin (rad): "
        + ", ".join(f"{name} {value:.3f}" for name, value in margins.items()),
        "  max joint speed / limit: "
        + ", ".join(f"{name} {value:.2f}" for name, value in velocity.items()),
        f"  min clearance arm-environment: {summary['min_distance_m'] * 1e3:.1f} mm",
        f"  min sigma(J) {summary['min_singular_value_m']:.4f} m/rad "
        f"(threshold {report.thresholds.min_singular_value_m:g}), "
        f"min Yoshikawa {summary['min_manipulability']:.2e}",
        f"  replay: max tracking error {summary['max_tracking_error_mm']:.3f} mm, "
        f"max torque / limit {summary['max_torque_ratio']:.2f}",
    ]
    return lines
