"""One result on the render scene: the state that a frame at fractional step s shows.

At step s (see ``timeline``) a view gives the arm's joints (``arm``), the deformed grid and
its colours (``field`` on the ``tissue_mesh`` grid), the needle track so far, the entry
point, the desired exit point, the actual exit point (shown during the last step, when the
needle is about to leave there: it is known from the final state) and the current exit
estimate (``exit_estimate``). Drawn positions are X + K u_s(X) (K = magnify), colours use
the true |u_s(X)|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.render.arm import ArmMotion, stitch_from_result
from stitchsim.render.exit_estimate import exit_crossing_mm, exit_side_samples
from stitchsim.render.field import FieldHistory
from stitchsim.render.markers import add_cross, add_polyline, add_sphere
from stitchsim.render.tissue_mesh import TissueMesh
from stitchsim.robot.frames import TissueFrame

#: Decorations lie in front of the cut face n_t = 0 (toward the cameras) but their front
#: stays at DECORATION_FRONT_MM, or at 3/4 of the needle wire's radius if that is less, so
#: behind the front of the wire (its radius: 0.33 mm for SH, 0.485 mm for CT-1): they never
#: hide the needle: where the needle lies in the track it covers it, and beyond the needle's
#: tip the track shows.
DECORATION_FRONT_MM = 0.2
WIRE_FRONT_FRACTION = 0.75
MARKER_LIFT_MM = 0.3
"""The entry and exit spheres rest this far above their point (which stays visible)."""

ENTRY_RGBA = (0.1, 0.9, 0.25, 1.0)
DESIRED_EXIT_RGBA = (1.0, 1.0, 1.0, 1.0)
EXIT_RGBA = (1.0, 0.15, 0.1, 1.0)
TRACK_RGBA = (1.0, 0.45, 0.0, 1.0)
OUTLINE_RGBA = (0.92, 0.92, 0.92, 0.9)

ENTRY_RADIUS_MM = 0.6
EXIT_RADIUS_MM = 0.7
CROSS_HALF_LENGTH_MM = 1.3
CROSS_RADIUS_MM = 0.15
TRACK_RADIUS_MM = 0.08
OUTLINE_RADIUS_MM = 0.07


def decoration_front_mm(wire_diameter_mm: float) -> float:
    """n_t (mm) of the decorations' front for a needle wire of this diameter (mm).

    Args:
        wire_diameter_mm: the needle wire's diameter, mm.

    Returns:
        min(DECORATION_FRONT_MM, WIRE_FRONT_FRACTION * wire radius), mm along n_t.
    """
    return min(DECORATION_FRONT_MM, WIRE_FRONT_FRACTION * 0.5 * wire_diameter_mm)


@dataclass(frozen=True)
class FrameState:
    """What one panel of one frame shows (tissue plane, mm; drawn positions magnified).

    Attributes:
        step: fractional insertion step s.
        theta_rad: needle tip angle at s, rad.
        centre_mm: (2,) needle centre at s, mm.
        qpos: (nq,) the arm's full qpos (rad, m for slide joints).
        grid_mm: (ng, 2) drawn positions of the mesh grid, X + K u.
        colour_values: (ng,) |u| / colour_max in [0, 1].
        track_mm: (k, 2) drawn track so far (material points the tip has passed).
        entry_mm: (2,) drawn entry point.
        desired_exit_mm: (2,) drawn desired exit point.
        exit_mm: (2,) drawn actual exit point, or None before the last step.
        exit_estimate_mm: reference abscissa (x_t) where the needle would leave now, or
            None.
        exit_error_estimate_mm: |exit estimate - desired exit| (reference x_t), or None.
        final: s is the last step.
        grasp_force_N: (2,) force of the forceps' jaws on the tissue at s (tissue plane, N),
            or None for a plan without a grasp.
    """

    step: float
    theta_rad: float
    centre_mm: NDArray[np.float64]
    qpos: NDArray[np.float64]
    grid_mm: NDArray[np.float64]
    colour_values: NDArray[np.float64]
    track_mm: NDArray[np.float64]
    entry_mm: NDArray[np.float64]
    desired_exit_mm: NDArray[np.float64]
    exit_mm: NDArray[np.float64] | None
    exit_estimate_mm: float | None
    exit_error_estimate_mm: float | None
    final: bool
    grasp_force_N: NDArray[np.float64] | None = None


class StitchView:
    """Precomputed fields and the arm motion of one result, and its frames.

    Args:
        result: the InsertionResult.
        model: the compiled render scene (``tissue_mesh`` elements added).
        frame: the tissue frame of that scene.
        mesh: the bound TissueMesh.
        arm: the result's arm motion on that scene.
        magnify: K, the deformation drawn at K times its size.
        colour_max_mm: |u| shown at the top of the colour scale, mm.
    """

    def __init__(self, result, model: mujoco.MjModel, frame: TissueFrame, mesh: TissueMesh,
                 arm: ArmMotion, magnify: float = 1.0, colour_max_mm: float = 1.0) -> None:
        self.result = result
        self.model = model
        self.frame = frame
        self.mesh = mesh
        self.arm = arm
        self.magnify = float(magnify)
        self.colour_max_mm = float(colour_max_mm)
        self.data = mujoco.MjData(model)
        sc = result.scenario
        self.radius_mm = sc.needle.radius_mm
        self.front_mm = decoration_front_mm(sc.needle.wire_diameter_mm)
        self.n_steps = len(result.steps)
        stitch = stitch_from_result(result, with_loads=True)
        self.theta_rad = stitch.theta_rad
        self.centre_mm = stitch.centre_mm
        self.grasp_centre_mm = stitch.grasp_centre_mm
        self.grasp_force_N = stitch.grasp_force_N
        self.grasp_width_mm = stitch.grasp_width_mm
        #: the panel shows the second arm (the scene has it and this plan uses it)
        self.shows_grasper = stitch.has_grasp
        self.grid_field = FieldHistory(result, mesh.grid.points_mm)
        self.track_reference_mm = np.asarray(result.track_reference_mm, dtype=float)
        self.track_field = FieldHistory(result, self.track_reference_mm)
        self.marker_points_mm = np.vstack([self.track_reference_mm[0], result.desired_exit_mm,
                                           result.exit_point_mm])
        self.marker_field = FieldHistory(result, self.marker_points_mm)
        self.top_samples_mm = exit_side_samples(sc.bite.centre_x_mm, self.radius_mm,
                                                sc.bite.turn_sign, sc.tissue.width_mm,
                                                sc.tissue.height_mm)
        # the exit as the insertion finds it: on the surface as the needle holds it
        self.top_field = FieldHistory(result, self.top_samples_mm,
                                      hold_radius_mm=sc.needle.track_hold_radius_mm)
        self.desired_exit_x_mm = float(result.desired_exit_mm[0])
        self.ik_misses = int(np.count_nonzero(~arm.trajectory.converged))
        W, H = sc.tissue.width_mm, sc.tissue.height_mm
        self.outline_mm = np.array([[0.0, 0.0], [W, 0.0], [W, H], [0.0, H], [0.0, 0.0]])

    def framing_points_mm(self, points_per_step: int = 1) -> NDArray[np.float64]:
        """Tissue-plane points (mm, drawn positions) the close-up must show in every frame:
        the deformed tissue around the bite (reference |X - c| <= 2.5 R, Y >= H - 3 R),
        the needle's circle (centre +- R) and the forceps' jaws, at every step.

        Args:
            points_per_step: samples of the fractional step per insertion step.

        Returns:
            (k, 2) float, tissue plane, mm.
        """
        sc = self.result.scenario
        c, H, R = sc.bite.centre_x_mm, sc.tissue.height_mm, self.radius_mm
        grid = self.mesh.grid.points_mm
        near = (np.abs(grid[:, 0] - c) <= 2.5 * R) & (grid[:, 1] >= H - 3.0 * R)
        history = FieldHistory(self.result, grid[near])
        out = []
        for s in np.linspace(0.0, self.n_steps, self.n_steps * points_per_step + 1):
            out.append(grid[near] + self.magnify * history.at(s))
            centre = np.array([np.interp(s, np.arange(self.n_steps + 1.0), self.centre_mm[:, k])
                               for k in range(2)])
            out.append(centre + R * np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]))
        if self.grasp_centre_mm is not None and self.grasp_width_mm is not None:
            w = 0.5 * self.grasp_width_mm
            for g in self.grasp_centre_mm:
                out.append(g + np.array([[-w, -4.0], [w, 6.0]]))
        return np.vstack(out)

    def max_displacement_mm(self) -> float:
        """Largest |u| on the grid over all steps, mm (true scale)."""
        return self.grid_field.max_magnitude_mm()

    # ---------------------------------------------------------------- state
    def state_at(self, step: float) -> FrameState:
        """The panel's state at fractional step ``step`` (clipped to [0, N]).

        Args:
            step: the fractional insertion step s.

        Returns:
            The ``FrameState`` at s.
        """
        s = float(np.clip(step, 0.0, self.n_steps))
        knots = np.arange(self.n_steps + 1, dtype=float)
        theta = float(np.interp(s, knots, self.theta_rad))
        centre = np.array([np.interp(s, knots, self.centre_mm[:, c]) for c in range(2)])
        K = self.magnify
        u_grid = self.grid_field.at(s)
        colour = np.linalg.norm(u_grid, axis=1) / self.colour_max_mm
        u_track = self.track_field.at(s)
        drawn_track = self.track_reference_mm + K * u_track
        done = int(math.floor(s + 1e-9))
        track = drawn_track[:done + 1]
        w = s - done
        if w > 1e-9 and done + 1 < len(drawn_track):  # the tip is between two track points
            track = np.vstack([track, (1.0 - w) * drawn_track[done] + w * drawn_track[done + 1]])
        markers = self.marker_points_mm + K * self.marker_field.at(s)
        final = s >= self.n_steps - 1e-9
        in_last_step = s > self.n_steps - 1 + 1e-9
        crossing = exit_crossing_mm(self.top_samples_mm, self.top_field.at(s), centre,
                                    self.radius_mm)
        return FrameState(
            step=s, theta_rad=theta, centre_mm=centre, qpos=self.arm.qpos(s),
            grid_mm=self.mesh.grid.points_mm + K * u_grid, colour_values=colour,
            track_mm=track, entry_mm=markers[0], desired_exit_mm=markers[1],
            exit_mm=markers[2] if in_last_step else None, exit_estimate_mm=crossing,
            exit_error_estimate_mm=(None if crossing is None
                                    else abs(crossing - self.desired_exit_x_mm)),
            final=final,
            grasp_force_N=(None if self.grasp_force_N is None else np.array(
                [np.interp(s, knots, self.grasp_force_N[:, c]) for c in range(2)])))

    # ------------------------------------------------------------- drawing
    def apply(self, state: FrameState) -> mujoco.MjData:
        """Pose the arm (kinematics) and write the deformed mesh into the model.

        Args:
            state: the frame's state (``state_at``).

        Returns:
            The view's MjData, with the kinematics (and the camera and light poses) of
            ``state``.
        """
        self.data.qpos[:] = state.qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        self.mesh.update(self.model, self.frame, state.grid_mm, state.colour_values)
        return self.data

    def _world(self, points_mm: NDArray[np.float64], offset_mm: float) -> NDArray[np.float64]:
        points = np.atleast_2d(points_mm)
        return self.frame.points3_to_world(
            np.column_stack([points, np.full(len(points), offset_mm)]))

    def _depth(self, radius_mm: float) -> float:
        """n_t (mm) of a decoration's centre line so that its front is at self.front_mm."""
        return self.front_mm - radius_mm

    def decorate(self, state: FrameState, scene: mujoco.MjvScene) -> None:
        """Add the undeformed outline, the track and the markers to a scene (after
        mjv_updateScene).

        Args:
            state: the frame's state (tissue plane, mm, drawn positions).
            scene: the MjvScene to add user geoms to (world frame, m).
        """
        _depth = self._depth
        mm = self.frame.offsets_to_world(np.eye(3))  # world vector of 1 mm along each axis
        mm_to_m = float(np.linalg.norm(mm[0]))
        add_polyline(scene, self._world(self.outline_mm, _depth(OUTLINE_RADIUS_MM)),
                     OUTLINE_RADIUS_MM * mm_to_m, OUTLINE_RGBA)
        if len(state.track_mm) >= 2:
            add_polyline(scene, self._world(state.track_mm, _depth(TRACK_RADIUS_MM)),
                         TRACK_RADIUS_MM * mm_to_m, TRACK_RGBA)
        lift = np.array([0.0, MARKER_LIFT_MM])  # spheres sit on the surface above the point
        add_sphere(scene, self._world(state.entry_mm + lift + [0.0, ENTRY_RADIUS_MM],
                                      _depth(ENTRY_RADIUS_MM))[0], ENTRY_RADIUS_MM * mm_to_m,
                   ENTRY_RGBA)
        add_cross(scene, self._world(state.desired_exit_mm, _depth(CROSS_RADIUS_MM))[0],
                  mm[0] / mm_to_m, mm[1] / mm_to_m, CROSS_HALF_LENGTH_MM * mm_to_m,
                  CROSS_RADIUS_MM * mm_to_m, DESIRED_EXIT_RGBA)
        if state.exit_mm is not None:
            add_sphere(scene, self._world(state.exit_mm + lift + [0.0, EXIT_RADIUS_MM],
                                          _depth(EXIT_RADIUS_MM))[0], EXIT_RADIUS_MM * mm_to_m,
                       EXIT_RGBA)

    def text(self, state: FrameState, short: bool = False) -> list[str]:
        """The info strip's two state rows: step, tip angle (and the drawing scale, IK
        misses); exit error (and grasp force).

        Args:
            state: the frame's state.
            short: terser words for a narrow panel.

        Returns:
            The two rows (angles in deg, lengths in mm, the grasp force in N).
        """
        r = self.result
        if state.final:
            error = f"{r.exit_error_mm:.2f} mm" + ("" if short else " (final)")
        elif state.exit_error_estimate_mm is not None:
            error = f"{state.exit_error_estimate_mm:.2f} mm" + (" est." if short
                                                                 else " (estimate)")
        else:
            error = "-"
        first = (f"step {state.step:.1f} / {self.n_steps}   "
                 f"theta {math.degrees(state.theta_rad):+.0f} deg")
        if self.magnify != 1.0:
            first += f"   deformation x{self.magnify:g}"
        if self.ik_misses:
            first += f"   IK missed {self.ik_misses}"
        second = ("exit " if short else "exit error ") + error
        if state.grasp_force_N is not None:
            second += f"   grasp {math.hypot(*state.grasp_force_N):.2f} N"
        return [first, second]
