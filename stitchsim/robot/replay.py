"""Dynamic replay of a joint trajectory: position servos, gravity, the tissue's load on the needle.

The model is stepped with ``mj_step`` (timestep 1 ms, gravity on). Each actuator is a
position servo, tau = kp (u - q) - kv qdot, clamped to the torque limit. The command is the
trajectory interpolated in time (a C1 monotone cubic, PCHIP, through the waypoints, which
does not overshoot them) plus a velocity feed-forward,

    u(t) = q_ref(t) + (kv / kp) qdot_ref(t),

so that tau = kp (q_ref - q) + kv (qdot_ref - qdot): a PD law on position and velocity
error. The arm starts and ends at rest, so the path is re-timed with a trapezoidal speed
profile: the path time tau(t) speeds up from 0 to the nominal rate over ``ramp_time_s`` (one
insertion step by default) and slows down likewise at the end,

    tau = t^2 / (2 T_r)                     for t <= T_r,
    tau = T_r / 2 + (t - T_r)               in between,
    tau = T - (T + T_r - t)^2 / (2 T_r)     for t >= T, total time T + T_r,

(T the stitch duration); in between the arm moves at the stitch's nominal speed, which is
what the velocity check of stitchsim.robot.feasibility uses. Gravity is compensated by the
joint motors (``actuatorgravcomp`` in panda.xml), as the Panda's controller does, so it
counts against the torque limits.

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
from scipy.interpolate import PchipInterpolator

from stitchsim.robot.frames import rotation_angle_between, rotations_to_quats
from stitchsim.robot.scene import RobotScene
from stitchsim.robot.stitch import Stitch
from stitchsim.robot.trajectory import JointTrajectory

M_TO_MM = 1e3


@dataclass(frozen=True)
class ReplaySettings:
    """Integration settings."""

    timestep_s: float = 0.001
    velocity_feedforward: bool = True
    ramp_time_s: float | None = None
    """Speed ramp at start and end (s); None: one insertion step, at most the stitch time."""


@dataclass(frozen=True)
class ReplayResult:
    """Tracking and actuator effort of a replay, sampled at the trajectory's waypoints.

    Attributes:
        tracking_error_mm: (M,) |p_needle_centre(t_m) - p_planned_m| at each waypoint time, mm.
        orientation_error_rad: (M,) rotation angle between simulated and planned needle frame.
        torque_nm: (M, n) largest |tau_j| demanded in the steps up to waypoint m (since m-1),
            before clamping: servo torque plus gravity compensation, N m.
        torque_ratio: (M,) max_j |tau_j| / tau_max_j over the same steps.
        torque_at_waypoint_nm: (M, n) signed torque demand in the step that reaches
            waypoint m, N m.
        max_torque_nm: (n,) largest |tau_j| over the whole replay, N m.
        torque_limit_nm: (n,) the limits tau_max_j, N m.
        joint_names: names of the n joints.
        waypoint_time_s: (M,) re-timed time at which waypoint m is planned to be reached, s.
        duration_s: simulated time, s.
        n_steps: number of mj_step calls.
        grasp_tracking_error_mm: (M,) |p_grasp_centre(t_m) - p_planned_m|, mm; None
            without a grasp.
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

    def torque_ratio_of(self, columns: NDArray[np.int64]) -> NDArray[np.float64]:
        """(M,) max over the joints ``columns`` (one arm) of |tau_j| / tau_max_j."""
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


def trapezoid_time_scaling(
    times_s: NDArray[np.float64], stitch_time_s: float, ramp_time_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Path time tau(t) and rate dtau/dt of the trapezoidal profile (see module docstring)."""
    t = np.asarray(times_s, dtype=float)
    total = stitch_time_s + ramp_time_s
    if ramp_time_s <= 0.0:
        return np.clip(t, 0.0, stitch_time_s), np.where(t < stitch_time_s, 1.0, 0.0)
    rising = t <= ramp_time_s
    falling = t >= stitch_time_s
    tau = np.where(
        rising,
        t**2 / (2 * ramp_time_s),
        np.where(
            falling,
            stitch_time_s - np.clip(total - t, 0.0, None) ** 2 / (2 * ramp_time_s),
            0.5 * ramp_time_s + (t - ramp_time_s),
        ),
    )
    rate = np.where(
        rising,
        t / ramp_time_s,
        np.where(falling, np.clip(total - t, 0.0, None) / ramp_time_s, 1.0),
    )
    return tau, rate


def retimed_waypoint_times(
    path_times_s: NDArray[np.float64], ramp_time_s: float
) -> NDArray[np.float64]:
    """Inverse of trapezoid_time_scaling: real time t at which the path reaches each tau."""
    tau = np.asarray(path_times_s, dtype=float)
    stitch_time = float(tau[-1])
    if ramp_time_s <= 0.0:
        return tau.copy()
    half = 0.5 * ramp_time_s
    total = stitch_time + ramp_time_s
    return np.where(
        tau <= half,
        np.sqrt(2 * ramp_time_s * np.clip(tau, 0.0, None)),
        np.where(
            tau >= stitch_time - half,
            total - np.sqrt(2 * ramp_time_s * np.clip(stitch_time - tau, 0.0, None)),
            tau + half,
        ),
    )


def replay_trajectory(
    scene: RobotScene,
    trajectory: JointTrajectory,
    stitch: Stitch | None = None,
    settings: ReplaySettings | None = None,
) -> ReplayResult:
    """Simulate the arm following ``trajectory`` under gravity and the stitch's tissue load.

    The arm starts at rest at the first waypoint; the simulation runs until the last
    waypoint's time (at least one step).
    """
    settings = settings or ReplaySettings()
    model = copy.copy(scene.model)  # own options: contacts off, replay timestep
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    model.opt.timestep = settings.timestep_s
    return _simulate(scene, model, trajectory, stitch, settings)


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
    ramp = trajectory.step_time_s if settings.ramp_time_s is None else settings.ramp_time_s
    ramp = float(np.clip(ramp, 0.0, stitch_time))
    waypoint_times = retimed_waypoint_times(path_times, ramp)
    total_time = stitch_time + ramp
    n_steps = max(1, int(np.ceil(total_time / dt - 1e-9)))
    # Sample k is the state after step k, at time (k + 1) dt; waypoint m is read at the
    # first sample at or after its re-timed time (waypoint 0: the initial state).
    sample_times = (np.arange(n_steps) + 1) * dt
    command_times = np.arange(n_steps) * dt
    path_time, path_rate = trapezoid_time_scaling(command_times, stitch_time, ramp)

    # Reference q and qdot at each step start: a C1 monotone cubic (PCHIP) through the
    # waypoints in path time, so that the velocity reference has no jumps between steps.
    path = PchipInterpolator(path_times, trajectory.q, axis=0)
    q_ref = path(path_time)
    qdot_ref = path.derivative()(path_time) * path_rate[:, None]

    kp = model.actuator_gainprm[:, 0].copy()
    kv = -model.actuator_biasprm[:, 2].copy()
    command = q_ref + (kv / kp) * qdot_ref if settings.velocity_feedforward else q_ref
    low, high = model.actuator_ctrlrange.T
    command = np.clip(command, low, high)

    step_of_command = path_time / trajectory.step_time_s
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
    for m in range(1, len(trajectory)):
        stop = int(sample_index[m]) + 1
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
    )
