"""Inverse kinematics of a stitch with mink: the needle_centre site follows the needle pose
(and, with a second arm, the forceps' grasp_centre site follows the plan's grasp).

Each waypoint is solved by iterating mink's differential IK (a QP solved by daqp):

    min_dq  |W_f (J_f dq + e_f)|^2 + c_p^2 |dq + (q - q_home)|^2 + mu |dq|^2
    s.t.    q_min <= q + dq <= q_max             (ConfigurationLimit)
            |dq_i| <= dq_max_i * dt              (VelocityLimit)
            d_k(q) + n_k^T J_k dq >= d_min        (CollisionAvoidanceLimit, linearised)

where e_f is the body-frame SE(3) error of the ``needle_centre`` site (position in m,
orientation in rad) against the target, W_f = diag(position_cost * 1, orientation_cost * 1),
c_p the small posture cost that picks the redundant (elbow) degree of freedom, and
mu = lm_damping |W_f e_f|^2 a Levenberg-Marquardt term that only acts far from the target.
The step q <- q (+) dq is repeated until |p - p*| <= 0.01 mm and the rotation angle of
R*^T R <= 0.1 mrad, or an iteration cap. ``dt`` here is the solver's step, not time: the
velocity limit caps each iteration's joint step at dq_max * dt (a trust region that keeps
the iteration on the continuous branch); whether the arm can follow the stitch at its real
speed is checked afterwards from the waypoint times (stitchsim.robot.feasibility).

Collision avoidance keeps the arm links and the proximal driver shaft >= 5 mm from the
table, the tissue and the clamp; the needle, the jaws and the shaft segments over the block
are left out because they touch the tissue by design (stitchsim.robot.scene).

Two arms (a plan with a grasp): both arms are one mink Configuration (14 joints) and each
iteration is ONE QP over both: a second frame task ``grasp_centre`` (same costs; target:
the jaws' centre from the plan through TissueFrame, orientation world_R_tissue, constant),
the posture task, configuration and velocity limits over all joints, and collision
avoidance between each arm and the environment and between the two arms
(stitchsim.robot.scene lists the pairs; jaws, needle and the tool ends over the tissue are
left out by design). A waypoint has converged when both sites are within tolerance. The
Levenberg-Marquardt term is then per arm, mu_a = lm_damping |W_f e_a|^2 on arm a's joints
only (a mink DampingTask updated every iteration; the frame tasks' own lm_damping, which
mink adds on every joint, is off), so that a grasp far from its target does not slow the
needle arm down, nor the other way round.

Each waypoint starts from the previous solution (warm start); the first starts from the
keyframe "home" (and, if that stalls, from the solution of an unconstrained IK when it lies
within the joint ranges). The result is deterministic: same inputs, same floating-point operations.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.robot.frames import rotations_to_quats
from stitchsim.robot.scene import RobotScene
from stitchsim.robot.stitch import DEFAULT_WAYPOINTS_PER_STEP, Stitch, interpolate_stitch
from stitchsim.robot.trajectory import GraspTrajectory, JointTrajectory

QP_SOLVER = "daqp"


@dataclass(frozen=True)
class IkSettings:
    """IK tolerances, iteration caps and weights (units in the names).

    Attributes:
        position_tolerance_m: a site has converged when |p - p*| <= this, m.
        orientation_tolerance_rad: and the rotation angle of R*^T R <= this, rad.
        max_iterations: iteration cap of every waypoint but the first.
        max_initial_iterations: iteration cap of the first waypoint (from the home
            posture), and of each of its retries.
        solver_dt_s: the solver's step ``dt`` (not time: the velocity limit caps each
            iteration's joint step at dq_max * dt; module docstring).
        position_cost: the frame tasks' weight on the position error (in W_f).
        orientation_cost: the frame tasks' weight on the orientation error (in W_f).
        posture_cost: c_p, the posture task's weight on q - q_home (the redundant degree
            of freedom).
        lm_damping: the Levenberg-Marquardt factor: mu = lm_damping |W_f e_f|^2.
        qp_damping: the constant damping of ``mink.solve_ik`` (on every dof).
        collision_min_distance_m: d_min of the collision avoidance, m.
        collision_detection_distance_m: geom pairs farther apart than this are not in the
            collision constraint of an iteration, m.
        waypoints_per_step: IK waypoints per insertion step (``interpolate_stitch``).
    """

    position_tolerance_m: float = 1e-5
    orientation_tolerance_rad: float = 1e-4
    max_iterations: int = 50
    max_initial_iterations: int = 600
    solver_dt_s: float = 0.01
    position_cost: float = 1.0
    orientation_cost: float = 0.1
    posture_cost: float = 1e-4
    lm_damping: float = 1.0
    qp_damping: float = 1e-12
    collision_min_distance_m: float = 0.005
    collision_detection_distance_m: float = 0.03
    waypoints_per_step: int = DEFAULT_WAYPOINTS_PER_STEP


@dataclass(frozen=True)
class GraspTarget:
    """World pose of the grasp_centre site.

    Attributes:
        position_m: (3,) float, world frame, m.
        rotation: (3, 3) float, the site's axes as columns in world coordinates.
    """

    position_m: NDArray[np.float64]
    rotation: NDArray[np.float64]


@dataclass(frozen=True)
class WaypointSolution:
    """Result of the IK for one target pose (grasp errors: None without a grasp).

    ``converged``: every site within tolerance; ``needle_converged`` / ``grasp_converged``
    per arm (grasp_converged is True without a grasp).

    Attributes:
        q: (nq,) float, the model's whole qpos at the end (mink's configuration: rad, m for
            slide joints); ``RobotScene.qpos_indices`` picks the actuated joints.
        iterations: IK iterations spent.
        position_error_m: |p - p*| of the needle_centre site, world frame, m.
        orientation_error_rad: rotation angle of R*^T R of the needle_centre site, rad.
        converged: every site within tolerance.
        grasp_position_error_m: the same for the grasp_centre site, m; None without a grasp.
        grasp_orientation_error_rad: the same for the grasp_centre site, rad; None without
            a grasp.
        needle_converged: the needle_centre site within tolerance.
        grasp_converged: the grasp_centre site within tolerance (True without a grasp).
    """

    q: NDArray[np.float64]
    iterations: int
    position_error_m: float
    orientation_error_rad: float
    converged: bool
    grasp_position_error_m: float | None = None
    grasp_orientation_error_rad: float | None = None
    needle_converged: bool = True
    grasp_converged: bool = True


def rotation_error_rad(
    target_rotation: NDArray[np.float64], rotation: NDArray[np.float64]
) -> float:
    """Angle (rad) of target_rotation^T @ rotation, accurate near 0 (atan2 of sin and cos).

    Args:
        target_rotation: (3, 3) float, rotation matrix R*.
        rotation: (3, 3) float, rotation matrix R, in the same frame as R*.

    Returns:
        The rotation angle of R*^T R, in [0, pi], rad.
    """
    relative = target_rotation.T @ rotation
    sin_part = 0.5 * np.linalg.norm(
        [
            relative[2, 1] - relative[1, 2],
            relative[0, 2] - relative[2, 0],
            relative[1, 0] - relative[0, 1],
        ]
    )
    cos_part = 0.5 * (np.trace(relative) - 1.0)
    return float(np.arctan2(sin_part, cos_part))


class NeedleIk:
    """Iterative differential IK of the ``needle_centre`` site of a RobotScene (and of the
    ``grasp_centre`` site when the scene has the second arm: both in one QP).

    Args:
        scene: the compiled scene.
        settings: tolerances and weights.
        enforce_joint_limits: include mink's ConfigurationLimit (off only for diagnosis).
        avoid_collisions: include mink's CollisionAvoidanceLimit (off only for diagnosis).
    """

    def __init__(
        self,
        scene: RobotScene,
        settings: IkSettings | None = None,
        enforce_joint_limits: bool = True,
        avoid_collisions: bool = True,
    ) -> None:
        self.scene = scene
        self.settings = settings or IkSettings()
        model = scene.model
        self.configuration = mink.Configuration(model, scene.home_q.copy())
        self.frame_task = mink.FrameTask(
            "needle_centre",
            "site",
            position_cost=self.settings.position_cost,
            orientation_cost=self.settings.orientation_cost,
            lm_damping=self.settings.lm_damping,
        )
        self.posture_task = mink.PostureTask(model, cost=self.settings.posture_cost)
        self.posture_task.set_target(scene.home_q)
        self.tasks = [self.frame_task, self.posture_task]
        self.grasp_task: mink.FrameTask | None = None
        if scene.grasper is not None:
            self.grasp_task = mink.FrameTask(
                "grasp_centre",
                "site",
                position_cost=self.settings.position_cost,
                orientation_cost=self.settings.orientation_cost,
                lm_damping=self.settings.lm_damping,
            )
            self.tasks.insert(1, self.grasp_task)
            self.frame_task.lm_damping = 0.0
            self.grasp_task.lm_damping = 0.0
            self.arm_damping = mink.DampingTask(model, np.zeros(model.nv))
            self.tasks.append(self.arm_damping)
            self._arm_dofs = [
                (self.frame_task, scene.dof_indices[scene.arm_columns["needle"]]),
                (self.grasp_task, scene.dof_indices[scene.arm_columns["grasper"]]),
            ]
        self.limits: list[mink.Limit] = [
            mink.VelocityLimit(
                model,
                dict(zip(scene.joint_names, scene.velocity_limit_rad_s.tolist(), strict=True)),
            )
        ]
        if enforce_joint_limits:
            self.limits.append(mink.ConfigurationLimit(model))
        if avoid_collisions and len(scene.collision_pairs):
            geom_pairs = []
            for index in range(len(scene.arms)):
                rows = scene.collision_pairs[scene.collision_pair_arm == index]
                if len(rows):
                    geom_pairs.append((sorted({int(a) for a in rows[:, 0]}),
                                       sorted({int(b) for b in rows[:, 1]})))
            if len(scene.arm_pairs):
                geom_pairs.append((sorted({int(a) for a in scene.arm_pairs[:, 0]}),
                                   sorted({int(b) for b in scene.arm_pairs[:, 1]})))
            self.limits.append(
                mink.CollisionAvoidanceLimit(
                    model,
                    geom_pairs=geom_pairs,
                    minimum_distance_from_collisions=self.settings.collision_min_distance_m,
                    collision_detection_distance=self.settings.collision_detection_distance_m,
                )
            )

    def pose_errors(
        self,
        target_position: NDArray[np.float64],
        target_rotation: NDArray[np.float64],
        site: int | None = None,
    ) -> tuple[float, float]:
        """(|p - p*| in m, rotation angle of R*^T R in rad) of ``site`` (default
        needle_centre) at the current configuration.

        Args:
            target_position: p*, (3,) float, world frame, m.
            target_rotation: R*, (3, 3) float, world frame.
            site: a site id of the scene's model (None: ``needle_centre``).

        Returns:
            (position error in m, orientation error in rad).
        """
        data = self.configuration.data
        site = self.scene.needle_centre_site if site is None else site
        position_error = float(np.linalg.norm(data.site_xpos[site] - target_position))
        rotation = data.site_xmat[site].reshape(3, 3)
        return position_error, rotation_error_rad(target_rotation, rotation)

    def solve(
        self,
        target_position: NDArray[np.float64],
        target_rotation: NDArray[np.float64],
        max_iterations: int,
        q_start: NDArray[np.float64] | None = None,
        grasp: GraspTarget | None = None,
    ) -> WaypointSolution:
        """Iterate from q_start (default: the current configuration) toward the target pose
        (and the grasp's, required when the scene has the second arm).

        The iteration stops when every site is within tolerance, after ``max_iterations``,
        or when the QP has no solution; the configuration is left at the last iterate.

        Args:
            target_position: the needle_centre site's target p*, (3,) float, world frame, m.
            target_rotation: its target rotation R*, (3, 3) float, world frame.
            max_iterations: iteration cap.
            q_start: (nq,) float, the model's qpos to start from (None: the current
                configuration).
            grasp: the grasp_centre site's target (exactly when the scene has the forceps).

        Returns:
            The ``WaypointSolution`` at the last iterate.

        Raises:
            ValueError: a grasp target given without the forceps in the scene, or missing
                with them.
        """
        settings = self.settings
        if (grasp is None) != (self.grasp_task is None):
            raise ValueError("a grasp target is needed exactly when the scene has the forceps")
        if q_start is not None:
            self.configuration.update(np.asarray(q_start, dtype=float).copy())
        self.frame_task.set_target(
            mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(target_rotation), target_position
            )
        )
        if grasp is not None and self.grasp_task is not None:
            self.grasp_task.set_target(
                mink.SE3.from_rotation_and_translation(
                    mink.SO3.from_matrix(grasp.rotation), grasp.position_m
                )
            )
        grasp_site = None if self.scene.grasper is None else self.scene.grasper.grasp_centre_site

        def within(errors: tuple[float, float]) -> bool:
            return (errors[0] <= settings.position_tolerance_m
                    and errors[1] <= settings.orientation_tolerance_rad)

        iterations = 0
        grasp_errors: tuple[float, float] | None = None
        while True:
            position_error, orientation_error = self.pose_errors(target_position, target_rotation)
            needle_ok = within((position_error, orientation_error))
            grasp_ok = True
            if grasp is not None:
                grasp_errors = self.pose_errors(grasp.position_m, grasp.rotation, grasp_site)
                grasp_ok = within(grasp_errors)
            converged = needle_ok and grasp_ok
            if converged or iterations >= max_iterations:
                break
            if self.grasp_task is not None:
                self._update_arm_damping()
            try:
                velocity = mink.solve_ik(
                    self.configuration,
                    self.tasks,
                    settings.solver_dt_s,
                    solver=QP_SOLVER,
                    damping=settings.qp_damping,
                    limits=self.limits,
                )
            except mink.NoSolutionFound:
                break
            self.configuration.integrate_inplace(velocity, settings.solver_dt_s)
            iterations += 1
        return WaypointSolution(
            q=self.configuration.q,
            iterations=iterations,
            position_error_m=position_error,
            orientation_error_rad=orientation_error,
            converged=converged,
            grasp_position_error_m=None if grasp_errors is None else grasp_errors[0],
            grasp_orientation_error_rad=None if grasp_errors is None else grasp_errors[1],
            needle_converged=needle_ok,
            grasp_converged=grasp_ok,
        )


    def _update_arm_damping(self) -> None:
        """Per-arm LM damping: lambda_i = sqrt(lm_damping |W_f e_a|^2) on arm a's dofs."""
        cost = np.zeros(self.scene.model.nv)
        for task, dofs in self._arm_dofs:
            weighted = task.cost * task.compute_error(self.configuration)
            cost[dofs] = math.sqrt(self.settings.lm_damping * float(weighted @ weighted))
        self.arm_damping.set_cost(cost)


def solve_initial_waypoint(
    scene: RobotScene,
    ik: NeedleIk,
    target_position: NDArray[np.float64],
    target_rotation: NDArray[np.float64],
    settings: IkSettings,
    grasp: GraspTarget | None = None,
) -> WaypointSolution:
    """First waypoint from the home posture; if that stalls (a joint limit or an obstacle
    in the way), retry from the solution of an IK that ignores joint ranges and collisions,
    when that solution lies within the joint ranges.

    Args:
        scene: the compiled scene.
        ik: the scene's ``NeedleIk`` (its configuration is left at the returned solution).
        target_position: the needle_centre site's target, (3,) float, world frame, m.
        target_rotation: its target rotation, (3, 3) float, world frame.
        settings: ``max_initial_iterations`` caps each try.
        grasp: the grasp_centre site's target (exactly when the scene has the forceps).

    Returns:
        The retry's solution where it converged (its iterations counting all three tries),
        else the best effort from home.
    """
    solution = ik.solve(
        target_position, target_rotation, settings.max_initial_iterations, q_start=scene.home_q,
        grasp=grasp,
    )
    if solution.converged:
        return solution
    free_ik = NeedleIk(scene, settings, enforce_joint_limits=False, avoid_collisions=False)
    free = free_ik.solve(
        target_position, target_rotation, settings.max_initial_iterations, q_start=scene.home_q,
        grasp=grasp,
    )
    q = free.q[scene.qpos_indices]
    within = np.all((q >= scene.joint_range_rad[:, 0]) & (q <= scene.joint_range_rad[:, 1]))
    if free.converged and within:
        retry = ik.solve(
            target_position, target_rotation, settings.max_initial_iterations, q_start=free.q,
            grasp=grasp,
        )
        if retry.converged:
            return dataclasses.replace(
                retry, iterations=solution.iterations + free.iterations + retry.iterations)
    # Keep the best effort from home; the next waypoints warm-start from it.
    ik.configuration.update(solution.q)
    return solution


def site_poses(
    scene: RobotScene, q_rows: NDArray[np.float64], site: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """mj_kinematics of each row of q (actuated joints): world position (M, 3) m and
    quaternion (M, 4) (w, x, y, z), w >= 0, of ``site``.

    Args:
        scene: the compiled scene (the other joints stay at ``home_q``).
        q_rows: (M, n) float, the actuated joints (``scene.joint_names`` order), rad (m for
            prismatic joints).
        site: a site id of ``scene.model``.

    Returns:
        (positions (M, 3) float, world frame, m; quaternions (M, 4) w x y z, w >= 0).
    """
    model = scene.model
    data = mujoco.MjData(model)
    positions = np.empty((len(q_rows), 3))
    rotations = np.empty((len(q_rows), 3, 3))
    qpos = scene.home_q.copy()
    for index, q in enumerate(q_rows):
        qpos[scene.qpos_indices] = q
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        positions[index] = data.site_xpos[site]
        rotations[index] = data.site_xmat[site].reshape(3, 3)
    return positions, rotations_to_quats(rotations)


def grasp_targets(scene: RobotScene, grasp_centre_mm: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World targets of the grasp_centre site for jaws' centres in the tissue plane.

    Args:
        scene: the compiled scene (its tissue frame).
        grasp_centre_mm: (M, 2) float, the jaws' centres, tissue plane (mid-depth), mm.

    Returns:
        (positions (M, 3) float, world frame, m, through TissueFrame.points_to_world; the
        one constant rotation world_R_tissue (3, 3): the jaws do not rotate).
    """
    return scene.frame.points_to_world(grasp_centre_mm), scene.frame.world_R_tissue.copy()


def needle_site_poses(
    scene: RobotScene, q_rows: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """mj_kinematics of each row of q (actuated joints): needle_centre position and quat.

    Args:
        scene: the compiled scene (the other joints stay at ``home_q``).
        q_rows: (M, n) float, the actuated joints, rad (m for prismatic joints).

    Returns:
        (positions (M, 3) float, world frame, m; quaternions (M, 4) w x y z, w >= 0).
    """
    positions, quats, _ = needle_site_poses_and_tips(scene, q_rows)
    return positions, quats


def needle_site_poses_and_tips(
    scene: RobotScene, q_rows: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """needle_site_poses and the (M, 3) world position (m) of the needle_tip site.

    Args:
        scene: the compiled scene (the other joints stay at ``home_q``).
        q_rows: (M, n) float, the actuated joints, rad (m for prismatic joints).

    Returns:
        (needle_centre positions (M, 3) float, world frame, m; its quaternions (M, 4)
        w x y z, w >= 0; needle_tip positions (M, 3) float, world frame, m).
    """
    model = scene.model
    data = mujoco.MjData(model)
    positions = np.empty((len(q_rows), 3))
    rotations = np.empty((len(q_rows), 3, 3))
    tips = np.empty((len(q_rows), 3))
    qpos = scene.home_q.copy()
    for index, q in enumerate(q_rows):
        qpos[scene.qpos_indices] = q
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        positions[index] = data.site_xpos[scene.needle_centre_site]
        rotations[index] = data.site_xmat[scene.needle_centre_site].reshape(3, 3)
        tips[index] = data.site_xpos[scene.needle_tip_site]
    return positions, rotations_to_quats(rotations), tips


def solve_stitch_ik(
    scene: RobotScene, stitch: Stitch, settings: IkSettings | None = None
) -> JointTrajectory:
    """Solve the IK along a stitch resampled at settings.waypoints_per_step per step.

    The stitch's direction and needle radius must match the scene's needle
    (build_scene(direction=..., needle=...)). Waypoints that do not converge keep the best
    configuration found (flagged in ``converged``); the next waypoint warm-starts from it.

    Args:
        scene: the compiled scene (with the second arm exactly when the stitch has a grasp).
        stitch: the needle poses per insertion step (tissue plane, mm and rad).
        settings: tolerances, weights and waypoints per step (None: ``IkSettings()``).

    Returns:
        The ``JointTrajectory``, one row per waypoint (with ``grasp`` for two arms).

    Raises:
        ValueError: the stitch's direction, needle radius or grasp does not match the
            scene.
    """
    settings = settings or IkSettings()
    if stitch.direction != scene.direction:
        raise ValueError(
            f"stitch turns with direction {stitch.direction:+d} but the scene's needle is "
            f"built for {scene.direction:+d}"
        )
    if not math.isclose(stitch.radius_mm, scene.needle.radius_mm, rel_tol=1e-12):
        raise ValueError(
            f"stitch's needle radius {stitch.radius_mm:g} mm differs from the scene's needle "
            f"({scene.needle.radius_mm:g} mm)"
        )
    if stitch.has_grasp != (scene.grasper is not None):
        raise ValueError(
            "a stitch with a grasp needs the scene with the second arm (build_scene("
            "grasp_width_mm=...)), and one without a grasp the one-arm scene"
        )
    waypoints = interpolate_stitch(stitch, scene.config.step_time_s, settings.waypoints_per_step)
    target_positions, _ = scene.frame.needle_pose_to_world(waypoints.centre_mm, waypoints.theta_rad)
    target_rotations = scene.frame.needle_rotations_world(waypoints.theta_rad)
    grasp_positions = grasp_rotation = None
    if waypoints.grasp_centre_mm is not None:
        grasp_positions, grasp_rotation = grasp_targets(scene, waypoints.grasp_centre_mm)

    def grasp_at(index: int) -> GraspTarget | None:
        if grasp_positions is None or grasp_rotation is None:
            return None
        return GraspTarget(grasp_positions[index], grasp_rotation)

    ik = NeedleIk(scene, settings)
    count = len(waypoints)
    q_full = np.empty((count, scene.model.nq))
    iterations = np.empty(count, dtype=np.int64)
    position_errors = np.empty(count)
    orientation_errors = np.empty(count)
    converged = np.empty(count, dtype=bool)
    grasp_position_errors = np.zeros(count)
    grasp_orientation_errors = np.zeros(count)
    needle_converged = np.empty(count, dtype=bool)
    grasp_converged = np.empty(count, dtype=bool)
    for index in range(count):
        if index == 0:
            solution = solve_initial_waypoint(
                scene, ik, target_positions[0], target_rotations[0], settings, grasp_at(0)
            )
        else:
            # posture = the previous waypoint's joints: the redundant (elbow) motion stays
            # small between waypoints instead of drifting toward the home posture
            ik.posture_task.set_target(q_full[index - 1])
            solution = ik.solve(
                target_positions[index], target_rotations[index], settings.max_iterations,
                grasp=grasp_at(index),
            )
        q_full[index] = solution.q
        iterations[index] = solution.iterations
        position_errors[index] = solution.position_error_m
        orientation_errors[index] = solution.orientation_error_rad
        converged[index] = solution.converged
        needle_converged[index] = solution.needle_converged
        grasp_converged[index] = solution.grasp_converged
        if solution.grasp_position_error_m is not None:
            grasp_position_errors[index] = solution.grasp_position_error_m
            grasp_orientation_errors[index] = float(solution.grasp_orientation_error_rad or 0.0)
    q = q_full[:, scene.qpos_indices]
    positions, quats, tips = needle_site_poses_and_tips(scene, q)
    grasp = None
    if scene.grasper is not None and waypoints.grasp_centre_mm is not None:
        grasp_world, grasp_quats = site_poses(scene, q, scene.grasper.grasp_centre_site)
        grasp = GraspTrajectory(
            centre_mm=waypoints.grasp_centre_mm,
            centre_world_m=grasp_world,
            quat_world=grasp_quats,
            position_error_m=grasp_position_errors,
            orientation_error_rad=grasp_orientation_errors,
            converged=grasp_converged,
            needle_converged=needle_converged,
        )
    return JointTrajectory(
        joint_names=scene.joint_names,
        step_time_s=scene.config.step_time_s,
        step=waypoints.step,
        time_s=waypoints.time_s,
        theta_rad=waypoints.theta_rad,
        centre_mm=waypoints.centre_mm,
        q=q,
        needle_centre_world_m=positions,
        needle_quat_world=quats,
        ik_iterations=iterations,
        position_error_m=position_errors,
        orientation_error_rad=orientation_errors,
        converged=converged,
        needle_tip_world_m=tips,
        grasp=grasp,
    )
