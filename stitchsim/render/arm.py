"""The arm's motion for a result: mink IK along the stitch, interpolated per frame.

The stitch (needle centre and tip angle after each step 0..N) comes from the result: step 0
is the start pose (centre on the top surface at the bite centre, tip at the entry point),
step k >= 1 the result's ``steps[k-1]``. ``stitchsim.robot.ik.solve_stitch_ik`` solves it at
5 sub-waypoints per step (the same IK as ``check_feasibility``, without the replay and the
checks); a frame at fractional step s gets the joint positions interpolated linearly in s
between the waypoints around it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.robot.ik import solve_stitch_ik
from stitchsim.robot.scene import RobotScene, build_scenario_scene
from stitchsim.robot.stitch import stitch_from_result
from stitchsim.robot.trajectory import JointTrajectory

CLOSEUP_DEPTH_FRACTION = 0.4
"""The close-up camera aims at this fraction of the needle radius below the bite centre."""


def grasp_width_mm(results) -> float | None:
    """The jaw width of the first of ``results`` whose plan has a grasp (None: none has).

    Args:
        results: ``InsertionResult`` objects (one per panel).

    Returns:
        The grasp's ``width_mm``, mm, or None.
    """
    for result in results:
        grasp = getattr(getattr(result, "path", None), "grasp", None)
        if grasp is not None:
            return float(grasp.width_mm)
    return None


def build_render_scene(result, edit_spec: Callable[[mujoco.MjSpec], None] | None = None,
                       grasp_width: float | None = None) -> RobotScene:
    """The robot scene of a result's scenario (block, placement, direction, needle), with
    the close-up camera aimed at the bite.

    The close-up aims at (bite centre x, H - CLOSEUP_DEPTH_FRACTION R), tissue plane, mm.

    Args:
        result: an ``InsertionResult``.
        edit_spec: adds the renderer's elements to the spec before it is compiled.
        grasp_width: jaw width, mm: adds the second arm with the forceps (a panel of a plan
            without a grasp hides it); None: one arm.

    Returns:
        The compiled ``RobotScene``.
    """
    sc = result.scenario
    direction = stitch_from_result(result).direction
    bite = (sc.bite.centre_x_mm,
            sc.tissue.height_mm - CLOSEUP_DEPTH_FRACTION * sc.needle.radius_mm)
    return build_scenario_scene(sc, direction=direction, bite_point_mm=bite,
                                edit_spec=edit_spec, grasp_width_mm=grasp_width)


@dataclass(frozen=True)
class ArmMotion:
    """Joint trajectory of one result and the full qpos at any fractional step.

    Attributes:
        trajectory: the IK trajectory (its q: rad, m for a prismatic joint).
        home_qpos: (nq,) the scene's whole qpos at keyframe "home" (the joints not in the
            trajectory keep it).
        qpos_indices: (n,) the qpos address of each of the trajectory's joints.
    """

    trajectory: JointTrajectory
    home_qpos: NDArray[np.float64]
    qpos_indices: NDArray[np.int64]

    @property
    def n_steps(self) -> int:
        return int(round(self.trajectory.step[-1]))

    def qpos(self, step: float) -> NDArray[np.float64]:
        """Full qpos (nq,) at fractional step ``step`` (clipped to [0, N]), joints linear in s.

        Args:
            step: the fractional insertion step s.

        Returns:
            (nq,) float, the model's qpos (rad, m for slide joints).
        """
        q = self.home_qpos.copy()
        s = float(np.clip(step, 0.0, self.trajectory.step[-1]))
        waypoints = self.trajectory.step
        k = int(np.clip(np.searchsorted(waypoints, s, side="right") - 1, 0, len(waypoints) - 2))
        w = (s - waypoints[k]) / (waypoints[k + 1] - waypoints[k])
        q[self.qpos_indices] = (1.0 - w) * self.trajectory.q[k] + w * self.trajectory.q[k + 1]
        return q


def solve_arm_motion(scene: RobotScene, result) -> ArmMotion:
    """IK of the result's stitch on ``scene`` (which must be built for its scenario). A
    plan without a grasp on a two-arm scene (side by side with a counter-traction plan)
    is solved on its own one-arm scene, the same for the needle arm; the second arm then
    stays at home (hidden in that panel).

    Args:
        scene: the render scene (``build_render_scene``).
        result: an ``InsertionResult`` of the scene's scenario.

    Returns:
        The ``ArmMotion`` on ``scene``'s joints.
    """
    stitch = stitch_from_result(result)
    if scene.grasper is not None and not stitch.has_grasp:
        one = build_render_scene(result)
        trajectory = solve_stitch_ik(one, stitch)
        q = np.tile(scene.home_q[scene.qpos_indices], (len(trajectory), 1))
        q[:, scene.arm_columns["needle"]] = trajectory.q
        trajectory = dataclasses.replace(trajectory, joint_names=scene.joint_names, q=q)
    else:
        trajectory = solve_stitch_ik(scene, stitch)
    return ArmMotion(trajectory, scene.home_q.copy(), scene.qpos_indices.copy())
