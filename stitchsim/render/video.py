"""PNG frames and H.264 MP4 videos of stitches (atomic: temporary file + rename).

``prepare_views`` builds the render scene once (block, arm placement, the tissue mesh),
solves the arm's IK for every result and precomputes their fields; ``render_png`` and
``render_video`` then only pose, upload and draw. A video of results with N_a, N_b, ...
steps has max(N) * frames_per_step frames (``timeline``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio_v2
import imageio.v3 as iio
import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.errors import InputError
from stitchsim.files import atomic_path, atomic_write_bytes
from stitchsim.render.arm import build_render_scene, grasp_width_mm, solve_arm_motion
from stitchsim.render.colormap import nice_upper_bound
from stitchsim.render.renderer import (
    Panel,
    StitchRenderer,
    add_backdrop,
    add_forceps_blades,
    group_arm_links,
    group_table,
)
from stitchsim.render.settings import RenderSettings
from stitchsim.render.stitch_view import StitchView
from stitchsim.render.timeline import Timeline
from stitchsim.render.tissue_mesh import TissueMesh, tissue_grid
from stitchsim.robot.frames import TissueFrame
from stitchsim.robot.scene import RobotScene, aim_closeup

Progress = Callable[[int, int, str], None]

VIDEO_CODEC = "libx264"
VIDEO_PIXEL_FORMAT = "yuv420p"
VIDEO_QUALITY = 8
"""imageio-ffmpeg quality (0-10, 10 best; 8 keeps text and the thin needle crisp)."""
VIDEO_PRESET = "veryfast"
"""x264 preset: faster encoding than 'medium' at about the same size for these frames."""


@dataclass
class PreparedViews:
    """The render scene, its tissue mesh and one StitchView per result; ``framing_mm``
    is the tissue-plane box (low, high) (mm) that the close-up keeps in view.

    Attributes:
        scene: the compiled render scene (shared by every panel).
        mesh: the bound tissue mesh.
        views: one ``StitchView`` per result, left to right.
        framing_mm: ((2,) low, (2,) high) corners, tissue plane, mm; None: not aimed.
    """

    scene: RobotScene
    mesh: TissueMesh
    views: list[StitchView]
    framing_mm: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    @property
    def n_steps(self) -> int:
        return max(view.n_steps for view in self.views)


def _without_grasp(scenario) -> dict:
    out = scenario.to_dict()
    out.pop("grasp", None)
    return out


def check_same_scenario(results: Sequence) -> None:
    """InputError unless all results are of one scenario (they share one scene); a plan
    with a grasp may sit beside the same scenario without it.

    Args:
        results: ``InsertionResult`` objects, at least one.

    Raises:
        InputError: two results whose scenarios differ in more than the grasp.
    """
    first = _without_grasp(results[0].scenario)
    for other in results[1:]:
        if _without_grasp(other.scenario) != first:
            raise InputError(f"side by side: results of different scenarios "
                             f"({results[0].scenario.name!r}, {other.scenario.name!r})")


def prepare_views(results: Sequence, settings: RenderSettings) -> PreparedViews:
    """Build the scene with the tissue mesh, solve the IK of every result, precompute.

    The close-up is aimed so that every panel's tissue, needle and forceps stay in view;
    the colour scale's top is ``nice_upper_bound`` of the largest |u| (mm).

    Args:
        results: ``InsertionResult`` objects of one scenario, left to right.
        settings: the render settings (size, magnification).

    Returns:
        The ``PreparedViews``.

    Raises:
        ValueError: no results.
        InputError: results of different scenarios, or a bad arm placement or arm file.
    """
    if not results:
        raise ValueError("nothing to render")
    check_same_scenario(results)
    scenario = results[0].scenario
    t = scenario.tissue
    mesh = TissueMesh(tissue_grid(scenario), t.thickness_mm)

    def edit_spec(spec: mujoco.MjSpec) -> None:
        bench = spec.body("bench")
        frame = TissueFrame.from_pose(bench.pos, bench.quat, t.width_mm, t.height_mm,
                                      t.thickness_mm)
        mesh.add_to_spec(spec, frame)
        add_backdrop(spec)
        group_table(spec)
        add_forceps_blades(spec)

    scene = build_render_scene(results[0], edit_spec, grasp_width_mm(results))
    group_arm_links(scene.model)
    data = mujoco.MjData(scene.model)
    mujoco.mj_kinematics(scene.model, data)
    mesh.bind(scene.model, data)
    views = [StitchView(r, scene.model, scene.frame, mesh, solve_arm_motion(scene, r),
                        settings.magnify) for r in results]
    # The close-up keeps the deformed tissue, the needle and the forceps in view in every
    # frame of every panel (one fixed camera for the whole video).
    points = np.vstack([view.framing_points_mm() for view in views])
    framing = (points.min(axis=0), points.max(axis=0))
    # the panel's aspect; open_renderer aims again for the 3D view within the panel
    panel_width = settings.width // len(results)
    aim_closeup(scene.model, scene.block, *framing, panel_width / settings.height)
    colour_max = nice_upper_bound(max(view.max_displacement_mm() for view in views))
    for view in views:
        view.colour_max_mm = colour_max
    return PreparedViews(scene, mesh, views, framing)


def panel_title(result, with_scenario: bool = False) -> str:
    """A panel's title: plan name (and the grasp's x), final exit error.

    Args:
        result: an ``InsertionResult``.
        with_scenario: the scenario's name first (a single panel).

    Returns:
        The title (the grasp's reference x and the exit error in mm).
    """
    grasp = getattr(getattr(result, "path", None), "grasp", None)
    name = result.plan if grasp is None else (
        f"{result.plan} + grasp at {grasp.reference_mm[0]:.1f} mm")
    title = f"plan {name}: exit error {result.exit_error_mm:.2f} mm"
    return f"{result.scenario.name}, {title}" if with_scenario else title


def panels_at(prepared: PreparedViews, step: float) -> list[Panel]:
    """The panels of the frame at fractional step ``step`` (each titled; a single panel's
    title names the scenario too).

    Args:
        prepared: the prepared views.
        step: the fractional insertion step s (each view clips it to its [0, N]).

    Returns:
        One ``Panel`` per view, left to right.
    """
    single = len(prepared.views) == 1
    return [Panel(view, view.state_at(step), panel_title(view.result, with_scenario=single))
            for view in prepared.views]


def open_renderer(prepared: PreparedViews, settings: RenderSettings,
                  titled: bool = True) -> StitchRenderer:
    """A renderer for the prepared views; the close-up is aimed for its 3D view (the
    panel less title bar, if ``titled``, and info strip).

    Args:
        prepared: the prepared views.
        settings: size, camera, shadows, antialiasing, inset.
        titled: the panels have title bars.

    Returns:
        The ``StitchRenderer`` (close it, or use it as a context manager).

    Raises:
        InputError: no off-screen OpenGL context can be made.
    """
    renderer = StitchRenderer(prepared.scene.model, prepared.mesh.mesh_id, settings.width,
                              settings.height, settings.camera, shadows=settings.shadows,
                              antialias=settings.antialias, inset=settings.inset)
    if prepared.framing_mm is not None:
        aim_closeup(prepared.scene.model, prepared.scene.block, *prepared.framing_mm,
                    renderer.scene_aspect(len(prepared.views), titled))
    return renderer


def render_frame(prepared: PreparedViews, renderer: StitchRenderer, step: float
                 ) -> NDArray[np.uint8]:
    """One frame (height, width, 3) uint8 at fractional step ``step``.

    Args:
        prepared: the prepared views.
        renderer: an open renderer for them.
        step: the fractional insertion step s.

    Returns:
        (height, width, 3) uint8 RGB, rows top to bottom.
    """
    return renderer.render(panels_at(prepared, step))


def check_step(prepared: PreparedViews, step: int) -> None:
    """InputError unless 0 <= step <= N (the results' largest step count).

    Args:
        prepared: the prepared views.
        step: the insertion step asked for.

    Raises:
        InputError: ``step`` out of [0, N].
    """
    if not 0 <= step <= prepared.n_steps:
        raise InputError("check_step", "step", f"must be in [0, {prepared.n_steps}] (the "
                         f"stitch has {prepared.n_steps} steps), got {step}")


def render_png(results: Sequence, path: str | Path, settings: RenderSettings,
               step: int | None = None, prepared: PreparedViews | None = None
               ) -> NDArray[np.uint8]:
    """Write the frame at insertion step ``step`` (default: the last) as a PNG; returns it.

    Args:
        results: ``InsertionResult`` objects of one scenario, left to right.
        path: the PNG file (written atomically).
        settings: the render settings.
        step: the insertion step, 0..N (None: N).
        prepared: the views if already prepared (None: ``prepare_views``).

    Returns:
        (height, width, 3) uint8 RGB, the frame written.

    Raises:
        InputError: ``step`` out of range, results of different scenarios, or no
            off-screen OpenGL context.
    """
    prepared = prepared or prepare_views(results, settings)
    step = prepared.n_steps if step is None else step
    check_step(prepared, step)
    with open_renderer(prepared, settings) as renderer:
        image = render_frame(prepared, renderer, float(step))
    atomic_write_bytes(path, iio.imwrite("<bytes>", image, extension=".png"))
    return image


def render_video(results: Sequence, path: str | Path, settings: RenderSettings,
                 progress: Progress | None = None,
                 prepared: PreparedViews | None = None) -> int:
    """Write an H.264 MP4 of the results (side by side when several). The file appears
    only when complete.

    Args:
        results: ``InsertionResult`` objects of one scenario, left to right.
        path: the MP4 file.
        settings: size, camera, fps, frames per step, magnification.
        progress: called as ``progress(done, total, label)`` after each frame.
        prepared: the views if already prepared (None: ``prepare_views``).

    Returns:
        The number of frames, max(N) * frames_per_step.

    Raises:
        InputError: results of different scenarios, or no off-screen OpenGL context.
    """
    path = Path(path)
    prepared = prepared or prepare_views(results, settings)
    timeline = Timeline(prepared.n_steps, settings.frames_per_step)
    with atomic_path(path) as temporary, open_renderer(prepared, settings) as renderer:
        writer = imageio_v2.get_writer(
            str(temporary), format="FFMPEG", mode="I", fps=settings.fps, codec=VIDEO_CODEC,
            pixelformat=VIDEO_PIXEL_FORMAT, quality=VIDEO_QUALITY, macro_block_size=2,
            ffmpeg_log_level="error", output_params=["-preset", VIDEO_PRESET])
        try:
            for index, step in enumerate(timeline.steps()):
                writer.append_data(render_frame(prepared, renderer, float(step)))
                if progress:
                    progress(index + 1, timeline.n_frames, f"step {step:.1f}")
        finally:
            writer.close()
    return timeline.n_frames
