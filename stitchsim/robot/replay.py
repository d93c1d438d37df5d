"""Dynamic replay of a joint trajectory: position servos, gravity, the tissue's load on the needle.

The model is stepped with ``mj_step`` (timestep 1 ms, gravity on). Each actuator is a
position servo, tau = kp (u - q) - kv qdot, clamped to the torque limit. The command is a
reference q_ref(t) plus a velocity feed-forward,

    u(t) = q_ref(t) + (kv / kp) qdot_ref(t),

so that tau = kp (q_ref - q) + kv (qdot_ref - qdot): a PD law on position and velocity
error. Gravity is compensated by the joint motors (``actuatorgravcomp`` in panda.xml), as
the Panda's controller does, so it counts against the torque limits.

The reference is what a trajectory generator would command from the waypoints q_m at their
planned times tau_m (the IK trajectory's ``time_s``): the linear interpolant through them,
at rest before tau_0 and after tau_{M-1}, whose velocity is piecewise constant,

    v_m = (q_{m+1} - q_m) / (tau_{m+1} - tau_m),    v_{-1} = v_{M-1} = 0,

blended at every waypoint by convolution with the triangle kernel of half-width h,

    K_h(s) = (h - |s|) / h^2  for |s| < h,  0 otherwise   (int K_h = 1),
    q_ref(t) = q_0 + sum_m dv_m R_h(t - h - tau_m),    dv_m = v_m - v_{m-1},
    R_h(x) = (x + h)^3 / (6 h^2)             for -h <= x <= 0,
    R_h(x) = x + (h - x)^3 / (6 h^2)         for 0 <= x <= h,
    R_h(x) = 0 for x <= -h,  x for x >= h,

so qdot_ref = sum_m dv_m C_h, qddot_ref = sum_m dv_m K_h and the jerk sum_m dv_m K_h', with
C_h = R_h' the kernel's integral (the speed changes along an S-curve over 2 h) and
K_h' = -sign(s) / h^2. Hence:

- q_ref is C2 with piecewise-constant jerk; it starts at rest at q_0 at t = 0 and stops at
  rest at q_{M-1} at t = T + 2 h (T = tau_{M-1}, the stitch duration). Waypoint m is due at
  t_m = tau_m + h (waypoint 0: the start, t = 0).
- qdot_ref(t) is a weighted mean (weights >= 0, sum 1) of the v_m, so no joint goes faster
  than the fastest v_m of the waypoints: the stitch's nominal speed, whose backward
  differences are what the velocity check of stitchsim.robot.feasibility reads.
- A velocity change dv_m alone asks |dv_m| / h of acceleration and |dv_m| / h^2 of jerk,
  and the reference passes it at |dv_m| h / 6 from the waypoint (a blended corner, like the
  parabolic blends of a linear path through via points, but C2). The tracking error at the
  waypoints includes this.

Changes closer than 2 h add up. h (``blend_time``) is the smallest value, at least half an
insertion step, at which the reference's peak acceleration and jerk (exact: the
acceleration is piecewise linear between the breakpoints tau_m and tau_m +- h) are within
every joint's limits (robot_rate_limits): for the Panda those of libfranka's rate limiter,
``kMaxJointAcceleration`` = 15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2 and ``kMaxJointJerk`` =
7500, 3750, 5000, 6250, 7500, 10000, 10000 rad/s^3 (include/franka/rate_limiting.h,
github.com/frankaemika/libfranka); a robot without such figures gets the minimum blend.
The path time tau = t - h gives the insertion step whose tissue load is applied.

Every mj_step's actuator forces (servo plus gravity compensation, before clamping) are read
against the limits: waypoint m's figure is the largest over the steps since waypoint m - 1,
the last waypoint's through the final stop.

The force F (N) and moment M (N mm, about n_t) that the tissue exerts on the needle at its
centre are mapped to the world by stitchsim.robot.frames and applied with
``xfrc_applied`` on the needle body, which MuJoCo applies at the body's centre of mass:
force F_w, torque M_w + (c - com) x F_w, with c the needle centre.

With the second arm (a plan with a grasp) both arms are servoed the same way, and the
tissue pushes the forceps with minus the jaws' force on the tissue, -f_grasp (tissue plane,
N, stitchsim.robot.stitch), applied likewise on the forceps body at grasp_centre (no
moment: the plan's grasp force is a resultant at the jaws). The needle's load acts on the
needle arm only, the grasp's on the grasper only; each arm's actuator forces are read
against its own limits.

Contacts are switched off in the replay: the tissue acts through the applied load, and the
arm's clearance from the environment is checked kinematically (stitchsim.robot.feasibility).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.robot.forceps import GRASPER_PREFIX
from stitchsim.robot.frames import rotation_angle_between, rotations_to_quats
from stitchsim.robot.scene import RobotScene
from stitchsim.robot.stitch import Stitch
from stitchsim.robot.trajectory import JointTrajectory

M_TO_MM = 1e3

PANDA_ACCELERATION_LIMIT_RAD_S2 = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""The Panda's joint acceleration limits (rad/s^2), libfranka ``kMaxJointAcceleration``
(include/franka/rate_limiting.h, github.com/frankaemika/libfranka)."""

PANDA_JERK_LIMIT_RAD_S3 = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
"""The Panda's joint jerk limits (rad/s^3), libfranka ``kMaxJointJerk`` (same file)."""


@dataclass(frozen=True)
class ReplaySettings:
    """Integration settings and the reference's blend (module docstring).

    Attributes:
        timestep_s: the replay's mj_step timestep, s.
        velocity_feedforward: command u = q_ref + (kv / kp) qdot_ref (False: u = q_ref).
        blend_time_s: half-width h of the triangle blend, s; None: blend_time() of the
            trajectory.
        acceleration_limit: per joint of one arm, rad/s^2 (repeated for each arm); None:
            the robot's (robot_rate_limits).
        jerk_limit: per joint of one arm, rad/s^3; None: the robot's.
        min_blend_time_s: smallest h, s; None: half an insertion step.
    """

    timestep_s: float = 0.001
    velocity_feedforward: bool = True
    blend_time_s: float | None = None
    """Half-width h of the triangle blend (s); None: blend_time() of the trajectory."""
    acceleration_limit: tuple[float, ...] | None = None
    """Per joint of one arm, rad/s^2 (repeated for each arm): the peak reference
    acceleration blend_time() keeps within; None: the robot's (robot_rate_limits)."""
    jerk_limit: tuple[float, ...] | None = None
    """Likewise for the jerk, rad/s^3."""
    min_blend_time_s: float | None = None
    """Smallest h (s); None: half an insertion step."""


@dataclass(frozen=True)
class ReplayResult:
    """Tracking and actuator effort of a replay, sampled at the trajectory's waypoints.

    Attributes:
        tracking_error_mm: (M,) |p_needle_centre(t_m) - p_planned_m| at each waypoint time, mm.
        orientation_error_rad: (M,) rotation angle between simulated and planned needle
            frame, rad.
        torque_nm: (M, n) largest |tau_j| demanded in the steps up to waypoint m (since m-1;
            the last waypoint's through the final stop), before clamping: servo torque plus
            gravity compensation, N m (N for a prismatic joint).
        torque_ratio: (M,) max_j |tau_j| / tau_max_j over the same steps.
        torque_at_waypoint_nm: (M, n) signed torque demand in the step that reaches
            waypoint m, N m (N for a prismatic joint).
        max_torque_nm: (n,) largest |tau_j| over the whole replay, N m (N if prismatic).
        torque_limit_nm: (n,) the limits tau_max_j, N m (N if prismatic).
        joint_names: names of the n joints.
        waypoint_time_s: (M,) t_m = tau_m + h, when waypoint m is due (waypoint 0: 0), s.
        duration_s: simulated time, T + 2 h, s.
        n_steps: number of mj_step calls.
        grasp_tracking_error_mm: (M,) |p_grasp_centre(t_m) - p_planned_m|, mm; None
            without a grasp.
        blend_time_s: h, the reference's blend half-width, s.
        max_reference_acceleration: (n,) max |qddot_ref_j|, rad/s^2 (m/s^2 if prismatic).
        max_reference_jerk: (n,) max |dddq_ref_j|, rad/s^3 (m/s^3 if prismatic).
    """

    tracking_error_mm: NDArray[np.float64]
    orientation_error_rad: NDArray[np.float64]
    torque_nm: NDArray[np.float64]
    torque_ratio: NDArray[np.float64]
    torque_at_waypoint_nm: NDArray[np.float64]
    max_torque_nm: NDArray[np.float64]
    torque_limit_nm: NDArray[np.float64]
    joint_names: tuple[str, ...]
    waypoint_time_s: NDArray[np.float64]
    duration_s: float
    n_steps: int
    grasp_tracking_error_mm: NDArray[np.float64] | None = None
    blend_time_s: float | None = None
    max_reference_acceleration: NDArray[np.float64] | None = None
    max_reference_jerk: NDArray[np.float64] | None = None

    def torque_ratio_of(self, columns: NDArray[np.int64]) -> NDArray[np.float64]:
        """(M,) max over the joints ``columns`` (one arm) of |tau_j| / tau_max_j.

        Args:
            columns: (k,) int, columns of ``joint_names`` (``RobotScene.arm_columns``).

        Returns:
            (M,) float, per waypoint.
        """
        return np.max(self.torque_nm[:, columns] / self.torque_limit_nm[columns], axis=1)

    @property
    def saturated(self) -> bool:
        """True if some joint asked for more than its torque limit."""
        return bool(np.any(self.torque_ratio > 1.0))

    def to_dict(self) -> dict[str, Any]:
        """Summary for JSON (per-waypoint arrays are in the feasibility report)."""
        return {
            "duration_s": self.duration_s,
            "n_steps": self.n_steps,
            "max_tracking_error_mm": float(np.max(self.tracking_error_mm)),
            "max_orientation_error_rad": float(np.max(self.orientation_error_rad)),
            "max_torque_nm": dict(zip(self.joint_names, self.max_torque_nm.tolist(), strict=True)),
            "torque_limit_nm": dict(
                zip(self.joint_names, self.torque_limit_nm.tolist(), strict=True)
            ),
            "max_torque_ratio": float(np.max(self.torque_ratio)),
            **({} if self.max_reference_acceleration is None else {
                "blend_time_s": self.blend_time_s,
                "max_reference_acceleration": dict(zip(
                    self.joint_names, self.max_reference_acceleration.tolist(), strict=True)),
                "max_reference_jerk": dict(zip(
                    self.joint_names, self.max_reference_jerk.tolist(), strict=True))}),
            **({} if self.grasp_tracking_error_mm is None else {
                "max_grasp_tracking_error_mm": float(np.max(self.grasp_tracking_error_mm))}),
        }


def _waypoint_loads(
    scene: RobotScene, stitch: Stitch | None, step: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World force (n, 3) N and moment (n, 3) N m at fractional insertion steps."""
    zeros = np.zeros((step.size, 3))
    if stitch is None:
        return zeros, zeros.copy()
    knots = np.arange(stitch.n_steps + 1, dtype=float)
    force = zeros
    moment = zeros.copy()
    if stitch.needle_force_N is not None:
        planar = np.column_stack([np.interp(step, knots, c) for c in stitch.needle_force_N.T])
        force = scene.frame.forces_to_world(planar)
    if stitch.needle_moment_Nmm is not None:
        moment = scene.frame.moments_to_world(np.interp(step, knots, stitch.needle_moment_Nmm))
    return force, moment


def _grasp_reaction(
    scene: RobotScene, stitch: Stitch | None, step: NDArray[np.float64]
) -> NDArray[np.float64]:
    """World force (n, 3) N of the tissue on the forceps, -f_grasp, at fractional steps."""
    if stitch is None or stitch.grasp_force_N is None:
        return np.zeros((step.size, 3))
    knots = np.arange(stitch.n_steps + 1, dtype=float)
    planar = np.column_stack([np.interp(step, knots, c) for c in stitch.grasp_force_N.T])
    return -scene.frame.forces_to_world(planar)


def blend_weights(
    x_s: NDArray[np.float64], blend_time_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The triangle kernel K_h of half-width h and its integrals at x (module docstring).

    Args:
        x_s: float array of any shape, the time offsets x, s.
        blend_time_s: the half-width h, s.

    Returns:
        (R, C, K, K'), each of the shape of ``x_s``: R(x) = (K_h * max(., 0))(x) (s),
        C = R' = int K_h (dimensionless), K = K_h (1/s), K' its slope (1/s^2);
        R = max(x, 0) and C = [x > 0] for |x| >= h.
    """
    h = float(blend_time_s)
    x = np.asarray(x_s, dtype=float)
    a = np.clip(x, -h, h)
    left = a <= 0.0
    ramp = np.where(left, (a + h) ** 3, 6 * h * h * a + (h - a) ** 3) / (6 * h * h)
    ramp = np.where(x >= h, x, ramp)
    cdf = np.where(left, (a + h) ** 2 / (2 * h * h), 1.0 - (h - a) ** 2 / (2 * h * h))
    density = (h - np.abs(a)) / (h * h)
    slope = np.where(np.abs(x) < h, -np.sign(x) / (h * h), 0.0)
    return ramp, cdf, density, slope


@dataclass(frozen=True)
class BlendedReference:
    """The replay's reference at the command times (S samples, n joints).

    Attributes:
        q: (S, n) position, rad (m for a prismatic joint).
        qdot: (S, n) velocity, rad/s (m/s).
        qddot: (S, n) acceleration, rad/s^2 (m/s^2).
        jerk: (S, n) jerk (piecewise constant between the breakpoints tau_m, tau_m +- h),
            rad/s^3 (m/s^3).
        path_time_s: (S,) tau = t - h, the planned (path) time the sample stands for, s.
        blend_time_s: h, s.
    """

    q: NDArray[np.float64]
    qdot: NDArray[np.float64]
    qddot: NDArray[np.float64]
    jerk: NDArray[np.float64]
    path_time_s: NDArray[np.float64]
    blend_time_s: float


def segment_velocities(
    path_times_s: NDArray[np.float64], q: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(M + 1, n) the waypoint-to-waypoint velocities v_{-1} = 0, v_0 .. v_{M-2}, v_{M-1} = 0
    of the linear interpolant: v_m = (q_{m+1} - q_m) / (tau_{m+1} - tau_m), the velocity
    check's backward differences, and at rest before the first and after the last waypoint.

    Args:
        path_times_s: (M,) float, the waypoints' planned times tau_m, s.
        q: (M, n) float, the waypoints, rad (m for a prismatic joint).

    Returns:
        (M + 1, n) float, rad/s (m/s for a prismatic joint).
    """
    inner = np.diff(q, axis=0) / np.diff(path_times_s)[:, None]
    rest = np.zeros((1, q.shape[1]))
    return np.vstack([rest, inner, rest])


def blended_reference(
    path_times_s: NDArray[np.float64],
    q: NDArray[np.float64],
    blend_time_s: float,
    times_s: NDArray[np.float64],
) -> BlendedReference:
    """q_ref(t) of the module docstring: the waypoints' linear interpolant, at rest before
    and after, convolved with the triangle kernel of half-width h, at real times t.

    Args:
        path_times_s: (M,) float, the waypoints' planned times tau_m, s.
        q: (M, n) float, the waypoints, rad (m for a prismatic joint).
        blend_time_s: h, s.
        times_s: (S,) float, the real times t, s (waypoint m is due at tau_m + h).

    Returns:
        The ``BlendedReference`` at ``times_s``.

    Raises:
        ValueError: ``blend_time_s`` is not > 0.
    """
    if not blend_time_s > 0.0:
        raise ValueError(f"blend_time_s must be > 0, got {blend_time_s}")
    path_times = np.asarray(path_times_s, dtype=float)
    jumps = np.diff(segment_velocities(path_times, q), axis=0)  # (M, n): dv_m at tau_m
    path_time = np.asarray(times_s, dtype=float) - blend_time_s
    ramp, cdf, density, slope = blend_weights(
        path_time[:, None] - path_times[None, :], blend_time_s)
    return BlendedReference(
        q=q[0] + ramp @ jumps,
        qdot=cdf @ jumps,
        qddot=density @ jumps,
        jerk=slope @ jumps,
        path_time_s=path_time,
        blend_time_s=float(blend_time_s),
    )


def replay_trajectory(
    scene: RobotScene,
    trajectory: JointTrajectory,
    stitch: Stitch | None = None,
    settings: ReplaySettings | None = None,
) -> ReplayResult:
    """Simulate the arm following ``trajectory`` under gravity and the stitch's tissue load.

    The arm starts at rest at the first waypoint; the simulation runs for T + 2 h (at least
    one step), until the reference has stopped at rest on the last waypoint.

    Args:
        scene: the scene the trajectory was solved on (copied: contacts off, the replay's
            timestep).
        trajectory: the IK trajectory (rad, m for prismatic joints; times in s).
        stitch: the needle loads (tissue plane, N and N mm) and grasp forces (N) per
            insertion step; None: no tissue load.
        settings: timestep, feed-forward and blend (None: ``ReplaySettings()``).

    Returns:
        The ``ReplayResult``, sampled at the waypoints.

    Raises:
        ValueError: a per-arm acceleration or jerk limit that does not fit the joints.
    """
    settings = settings or ReplaySettings()
    model = copy.copy(scene.model)  # own options: contacts off, replay timestep
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    model.opt.timestep = settings.timestep_s
    return _simulate(scene, model, trajectory, stitch, settings)


def reference_peaks(
    path_times_s: NDArray[np.float64], q: NDArray[np.float64], blend_time_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(n,) max |qddot_ref| and (n,) max |jerk| of the blended reference, exactly: the
    acceleration is piecewise linear and the jerk piecewise constant between the
    breakpoints tau_m - h, tau_m, tau_m + h.

    Args:
        path_times_s: (M,) float, the waypoints' planned times tau_m, s.
        q: (M, n) float, the waypoints, rad (m for a prismatic joint).
        blend_time_s: h, s.

    Returns:
        ((n,) float, rad/s^2; (n,) float, rad/s^3), m/s^2 and m/s^3 for a prismatic joint.
    """
    h = float(blend_time_s)
    tau = np.asarray(path_times_s, dtype=float)
    breaks = np.unique(np.concatenate([tau - h, tau, tau + h]))
    middles = 0.5 * (breaks[1:] + breaks[:-1])
    at_breaks = blended_reference(tau, q, h, breaks + h)
    between = blended_reference(tau, q, h, middles + h)
    return np.abs(at_breaks.qddot).max(axis=0), np.abs(between.jerk).max(axis=0)


PANDA_JOINT_NAMES = tuple(f"joint{k}" for k in range(1, 8))


def robot_rate_limits(
    scene: RobotScene,
) -> tuple[tuple[float, ...] | None, tuple[float, ...] | None]:
    """The acceleration and jerk limits per joint of one arm: the Panda's (libfranka's) when
    every arm of the scene is a Panda (joints joint1..joint7, the second arm's with the
    grasper_ prefix); otherwise (None, None): no published figures, the minimum blend.

    Args:
        scene: the compiled scene (its arms' joint names).

    Returns:
        (acceleration limits, rad/s^2; jerk limits, rad/s^3), 7 values each for one arm,
        or (None, None).
    """
    for arm, columns in scene.arm_columns.items():
        prefix = GRASPER_PREFIX if arm == "grasper" else ""
        names = tuple(scene.joint_names[c] for c in columns)
        if names != tuple(prefix + name for name in PANDA_JOINT_NAMES):
            return None, None
    return PANDA_ACCELERATION_LIMIT_RAD_S2, PANDA_JERK_LIMIT_RAD_S3


def _per_joint(limit: tuple[float, ...], n_joints: int, name: str) -> NDArray[np.float64]:
    """A per-arm limit repeated for each arm of an n-joint trajectory."""
    if n_joints % len(limit):
        raise ValueError(f"{name} has {len(limit)} values, not one per joint of each arm "
                         f"({n_joints} joints)")
    return np.tile(np.asarray(limit, dtype=float), n_joints // len(limit))


def blend_time(
    trajectory: JointTrajectory,
    acceleration_limit: tuple[float, ...] | None = PANDA_ACCELERATION_LIMIT_RAD_S2,
    min_blend_time_s: float | None = None,
    jerk_limit: tuple[float, ...] | None = PANDA_JERK_LIMIT_RAD_S3,
) -> float:
    """The smallest h >= h_min (half an insertion step by default) at which the blended
    reference's peak acceleration and jerk (reference_peaks) are within the limits.

    Starts from h = max(h_min, max_{m,j} |dv_mj| / a_max_j, max_{m,j} sqrt(|dv_mj| /
    j_max_j)) (one velocity change alone asks |dv| / h and |dv| / h^2) and widens it while
    nearby changes add up to more.

    Args:
        trajectory: the IK trajectory (its ``time_s`` are the tau_m, s).
        acceleration_limit: a_max per joint of one arm, repeated for each arm, rad/s^2;
            None: not checked.
        min_blend_time_s: h_min, s (None: half of ``trajectory.step_time_s``).
        jerk_limit: j_max per joint of one arm, repeated for each arm, rad/s^3; None: not
            checked.

    Returns:
        h, s.

    Raises:
        ValueError: a limit whose length does not divide the number of joints.
    """
    floor = 0.5 * trajectory.step_time_s if min_blend_time_s is None else min_blend_time_s
    n_joints = trajectory.q.shape[1]
    jumps = np.abs(np.diff(segment_velocities(trajectory.time_s, trajectory.q), axis=0))
    acceleration = (None if acceleration_limit is None
                    else _per_joint(acceleration_limit, n_joints, "acceleration_limit"))
    jerk = None if jerk_limit is None else _per_joint(jerk_limit, n_joints, "jerk_limit")
    h = float(floor)
    if acceleration is not None:
        h = max(h, float(np.max(jumps / acceleration)))
    if jerk is not None:
        h = max(h, float(np.sqrt(np.max(jumps / jerk))))
    if acceleration is None and jerk is None:
        return h
    for _ in range(50):
        peak_acceleration, peak_jerk = reference_peaks(trajectory.time_s, trajectory.q, h)
        over = 1.0
        if acceleration is not None:
            over = max(over, float(np.max(peak_acceleration / acceleration)))
        if jerk is not None:
            over = max(over, float(np.sqrt(np.max(peak_jerk / jerk))))
        if over <= 1.0 + 1e-9:
            break
        h *= over * (1.0 + 1e-6)
    return h


def _simulate(
    scene: RobotScene,
    model: mujoco.MjModel,
    trajectory: JointTrajectory,
    stitch: Stitch | None,
    settings: ReplaySettings,
) -> ReplayResult:
    data = mujoco.MjData(model)
    dt = settings.timestep_s
    path_times = trajectory.time_s
    stitch_time = float(path_times[-1])
    h = settings.blend_time_s
    if h is None:
        robot_acceleration, robot_jerk = robot_rate_limits(scene)
        h = blend_time(trajectory, settings.acceleration_limit or robot_acceleration,
                       settings.min_blend_time_s, settings.jerk_limit or robot_jerk)
    # Waypoint m is planned at t_m = tau_m + h (waypoint 0: the start, at rest there).
    waypoint_times = path_times + h
    waypoint_times[0] = 0.0
    total_time = stitch_time + 2 * h
    n_steps = max(1, int(np.ceil(total_time / dt - 1e-9)))
    # Sample k is the state after step k, at time (k + 1) dt; waypoint m is read at the
    # first sample at or after its time (waypoint 0: the initial state).
    sample_times = (np.arange(n_steps) + 1) * dt
    reference = blended_reference(path_times, trajectory.q, h, np.arange(n_steps) * dt)
    q_ref, qdot_ref = reference.q, reference.qdot

    kp = model.actuator_gainprm[:, 0].copy()
    kv = -model.actuator_biasprm[:, 2].copy()
    command = q_ref + (kv / kp) * qdot_ref if settings.velocity_feedforward else q_ref
    low, high = model.actuator_ctrlrange.T
    command = np.clip(command, low, high)

    # The loads follow the planned progress: the insertion step at path time tau.
    step_of_command = np.interp(reference.path_time_s, path_times, trajectory.step)
    force_world, moment_world = _waypoint_loads(scene, stitch, step_of_command)
    forceps = scene.grasper
    grasp_world = _grasp_reaction(scene, stitch, step_of_command)

    qpos = scene.home_q.copy()
    qpos[scene.qpos_indices] = trajectory.q[0]
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)

    needle = scene.needle_body
    centre_site = scene.needle_centre_site
    q_idx = scene.qpos_indices
    v_idx = scene.dof_indices
    n_joints = len(scene.joint_names)
    torque = np.empty((n_steps, n_joints))
    positions = np.empty((n_steps, 3))
    rotations = np.empty((n_steps, 3, 3))
    grasp_positions = np.empty((n_steps, 3))
    for k in range(n_steps):
        q_before = data.qpos[q_idx].copy()
        qdot_before = data.qvel[v_idx].copy()
        data.ctrl[:] = command[k]
        lever = data.site_xpos[centre_site] - data.xipos[needle]
        data.xfrc_applied[needle, :3] = force_world[k]
        data.xfrc_applied[needle, 3:] = moment_world[k] + np.cross(lever, force_world[k])
        if forceps is not None:
            arm = data.site_xpos[forceps.grasp_centre_site] - data.xipos[forceps.body]
            data.xfrc_applied[forceps.body, :3] = grasp_world[k]
            data.xfrc_applied[forceps.body, 3:] = np.cross(arm, grasp_world[k])
        mujoco.mj_step(model, data)
        servo = kp * (command[k] - q_before) - kv * qdot_before
        torque[k] = servo + data.qfrc_gravcomp[v_idx]
        positions[k] = data.site_xpos[centre_site]
        rotations[k] = data.site_xmat[centre_site].reshape(3, 3)
        if forceps is not None:
            grasp_positions[k] = data.site_xpos[forceps.grasp_centre_site]

    sample_index = np.searchsorted(sample_times, waypoint_times - 1e-12, side="left")
    sample_index = np.clip(sample_index, 0, n_steps - 1)
    sample_index[0] = -1  # waypoint 0 = initial state
    first = mujoco.MjData(model)
    first.qpos[:] = qpos
    mujoco.mj_kinematics(model, first)
    sampled_positions = positions[np.maximum(sample_index, 0)]
    sampled_rotations = rotations[np.maximum(sample_index, 0)]
    sampled_positions[0] = first.site_xpos[centre_site]
    sampled_rotations[0] = first.site_xmat[centre_site].reshape(3, 3)
    tracking_mm = (
        np.linalg.norm(sampled_positions - trajectory.needle_centre_world_m, axis=1) * M_TO_MM
    )
    orientation = rotation_angle_between(
        rotations_to_quats(sampled_rotations), trajectory.needle_quat_world
    )

    grasp_tracking = None
    if forceps is not None and trajectory.grasp is not None:
        sampled_grasp = grasp_positions[np.maximum(sample_index, 0)]
        sampled_grasp[0] = first.site_xpos[forceps.grasp_centre_site]
        grasp_tracking = (
            np.linalg.norm(sampled_grasp - trajectory.grasp.centre_world_m, axis=1) * M_TO_MM
        )

    torque_abs = np.abs(torque)
    limits = scene.torque_limit_nm
    per_waypoint = np.zeros((len(trajectory), n_joints))
    previous = 0
    last = len(trajectory) - 1
    for m in range(1, len(trajectory)):
        # the last waypoint's window runs on to the end, through the stop at rest
        stop = n_steps if m == last else int(sample_index[m]) + 1
        if stop > previous:
            per_waypoint[m] = torque_abs[previous:stop].max(axis=0)
            previous = stop
        else:
            per_waypoint[m] = per_waypoint[m - 1]
    per_waypoint[0] = torque_abs[0]
    return ReplayResult(
        tracking_error_mm=tracking_mm,
        orientation_error_rad=orientation,
        torque_nm=per_waypoint,
        torque_ratio=np.max(per_waypoint / limits, axis=1),
        torque_at_waypoint_nm=torque[np.maximum(sample_index, 0)],
        max_torque_nm=torque_abs.max(axis=0),
        torque_limit_nm=limits.copy(),
        joint_names=scene.joint_names,
        waypoint_time_s=waypoint_times,
        duration_s=n_steps * dt,
        n_steps=n_steps,
        grasp_tracking_error_mm=grasp_tracking,
        blend_time_s=h,
        max_reference_acceleration=np.abs(reference.qddot).max(axis=0),
        max_reference_jerk=np.abs(reference.jerk).max(axis=0),
    )
