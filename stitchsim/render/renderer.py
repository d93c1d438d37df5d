"""The off-screen renderer: OpenGL context, MjrContext, MjvScene, and the frame loop body.

A frame is one or more panels side by side in one off-screen buffer; each panel is one
result's ``StitchView`` at a ``FrameState``: pose the arm, write and upload the deformed
tissue mesh (``mjr_uploadMesh``), ``mjv_updateScene`` for the fixed camera, add the
decorations (user geoms), ``mjr_render`` into the panel's 3D view, then the 2D overlay
(title bar and info strip around the 3D view, ``overlay.panel_layout``).
``mjr_readPixels`` reads the whole buffer back (flipped: OpenGL's rows go bottom-up).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.errors import InputError
from stitchsim.render import active_gl_backend
from stitchsim.render.overlay import (
    STRIP_BACKGROUND_RGBA,
    PanelLayout,
    draw_separator,
    draw_strip,
    draw_title,
    fill,
    panel_layout,
    strip_text_width,
    text_width,
)
from stitchsim.render.stitch_view import FrameState, StitchView
from stitchsim.render.tissue_mesh import HIDDEN_GEOM_GROUP
from stitchsim.robot.forceps import (
    FORCEPS_RGBA,
    GRASPER_GEOM_GROUP,
    GRASPER_PREFIX,
    JAW_DEPTH_MM,
    JAW_HALF_THICKNESS_MM,
    JAW_TOP_MM,
)
from stitchsim.robot.frames import MM_TO_M

MULTISAMPLES = 4
"""Off-screen multisampling with antialiasing on."""

INSET_CAMERA = "closeup"
INSET_FRACTION = 0.36
"""Inset width as a fraction of the panel width."""

PRIMITIVE_SLICES = 20
PRIMITIVE_STACKS = 10
"""Tessellation of capsules, cylinders and spheres (MuJoCo's default 28 x 16 costs frame
time with a software renderer for no visible difference but on the largest cylinders in
the close-up)."""

TABLE_GEOM_GROUP = 3
"""Geom group the renderer gives the table and its legs (prepare_views): hidden in the
close-up, which looks along -n_t from in front of the block just above the table top, where
the table top lies between the camera and any tissue that sags below y_t = 0 (the model has
no support under the block); the overview shows it."""

ARM_LINK_GEOM_GROUP = TABLE_GEOM_GROUP
"""Geom group of the needle arm's links (all but the instrument on its flange): hidden in
the close-up as well, where the links nearest the camera would fill the top of the frame
out of focus; the overview shows them."""

GRASPER_LINK_GEOM_GROUP = 4
"""Geom group of the second arm's links and pedestal: shown only in the overview of a
panel with a grasp (its forceps stay in GRASPER_GEOM_GROUP, shown in the close-up too)."""

FLANGE_BODY = "flange"
"""The arm body that carries the instrument (driver and needle, or forceps)."""

BLADE_TIP_FRACTION = 0.4
"""A drawn forceps blade narrows to this fraction of the jaw width at its tip."""

BLADE_RGBA = tuple(0.85 * c for c in FORCEPS_RGBA[:3]) + (1.0,)
INSTRUMENT_MOUNTS = {"": "driver_adapter", GRASPER_PREFIX: "forceps_adapter"}
"""Each arm's (by prefix) instrument mount on the flange: grouped with the links (hidden in
the close-up, where it shows as a dark disc behind the tissue)."""


TABLE_GEOMS = ("table", "table_leg_0", "table_leg_1", "table_leg_2", "table_leg_3")

MAX_USER_GEOMS = 2000
"""Room in the scene for decorations beyond the model's own geoms."""

MARKER_KEY = "green: entry  x: desired exit  red: exit  line: undeformed"
MEDIUM_KEY = "green entry  x desired exit  red exit"
SHORT_KEY = "green entry  x desired  red exit"
KEYS = (MARKER_KEY, MEDIUM_KEY, SHORT_KEY)
"""The marker keys, longest first: the strip shows the longest that fits. The track (orange)
is not in them: it lies on the needle's arc, behind the wire, and shows only where the
needle has left it."""


@dataclass(frozen=True)
class Panel:
    """One result's view at one state; ``title`` is drawn at the top (side by side).

    Attributes:
        view: the result's ``StitchView``.
        state: its state in this frame (``StitchView.state_at``).
        title: the title bar's text, or None for no title bar.
    """

    view: StitchView
    state: FrameState
    title: str | None = None


BACKDROP_TEXTURE = "render_backdrop"
BACKDROP_TOP_RGB = (0.42, 0.5, 0.58)
BACKDROP_BOTTOM_RGB = (0.1, 0.11, 0.13)


def group_table(spec: mujoco.MjSpec) -> None:
    """Put the table geoms in TABLE_GEOM_GROUP (before compiling).

    Args:
        spec: the render scene's spec (geoms that it lacks are skipped).
    """
    for name in TABLE_GEOMS:
        geom = spec.geom(name)
        if geom is not None:
            geom.group = TABLE_GEOM_GROUP


def group_arm_links(model: mujoco.MjModel) -> None:
    """Move the arms' link geoms (the bodies from each arm's base to its flange, and the
    second arm's pedestal) to ARM_LINK_GEOM_GROUP / GRASPER_LINK_GEOM_GROUP of the compiled
    render model; the instruments on the flanges keep their groups. An arm without a
    FLANGE_BODY is left as it is.

    Args:
        model: the compiled render model; its ``geom_group`` is changed in place.
    """
    for prefix, group in (("", ARM_LINK_GEOM_GROUP), (GRASPER_PREFIX, GRASPER_LINK_GEOM_GROUP)):
        try:
            flange = model.body(prefix + FLANGE_BODY).id
        except KeyError:
            continue
        chain = set()
        body = int(model.body_parentid[flange])
        while body > 0:
            chain.add(body)
            body = int(model.body_parentid[body])
        links = chain | {b for b in range(1, model.nbody)
                         if model.body(b).name == prefix + "pedestal" and prefix}
        for geom in range(model.ngeom):
            if (int(model.geom_bodyid[geom]) in links
                    or model.geom(geom).name == INSTRUMENT_MOUNTS[prefix]):
                model.geom_group[geom] = group


def _prism(half_top: float, half_tip: float, y_top: float, y_tip: float, z_low: float,
           z_high: float) -> list[float]:
    """Vertices (flat, m) of a prism whose x extent tapers from half_top to half_tip."""
    out = []
    for y, half in ((y_top, half_top), (y_tip, half_tip)):
        for x in (-half, half):
            for z in (z_low, z_high):
                out += [x, y, z]
    return out


def add_forceps_blades(spec: mujoco.MjSpec) -> None:
    """Draw the forceps' jaws as two thin steel blades that taper to their tips (before
    compiling; render scene only): each box jaw ``grasp_jaw_near`` / ``grasp_jaw_far`` goes
    to HIDDEN_GEOM_GROUP and a tapered mesh of its size and place, without contacts, is
    drawn instead; the hinge gets the blades' colour. Nothing without forceps. (The render
    scene is only posed, never stepped: the meshes' mass changes nothing.)

    Args:
        spec: the render scene's spec (in metres).
    """
    body = spec.body("forceps")
    if body is None:
        return
    mm = MM_TO_M
    for name in ("near", "far"):
        jaw = spec.geom(f"grasp_jaw_{name}")
        if jaw is None:
            continue
        jaw.group = HIDDEN_GEOM_GROUP
        half = float(jaw.size[0])  # the box's x half size
        z = float(jaw.pos[2])
        vertices = _prism(half, BLADE_TIP_FRACTION * half, JAW_TOP_MM * mm,
                          -JAW_DEPTH_MM * mm, z - JAW_HALF_THICKNESS_MM * mm,
                          z + JAW_HALF_THICKNESS_MM * mm)
        mesh = spec.add_mesh(name=f"render_blade_{name}", uservert=vertices)
        body.add_geom(name=f"render_blade_{name}", type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=mesh.name, contype=0, conaffinity=0,
                      group=GRASPER_GEOM_GROUP, rgba=list(BLADE_RGBA))
    hinge = spec.geom("grasp_hinge")
    if hinge is not None:
        hinge.rgba = list(BLADE_RGBA)


def add_backdrop(spec: mujoco.MjSpec) -> None:
    """A gradient skybox behind the scene (before compiling; the default is black).

    Args:
        spec: the render scene's spec.
    """
    spec.add_texture(name=BACKDROP_TEXTURE, type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=list(BACKDROP_TOP_RGB),
                     rgb2=list(BACKDROP_BOTTOM_RGB), width=256, height=1536)


def _context_error(backend: str, exc: BaseException) -> InputError:
    reason = " ".join(str(exc).split()) or exc.__class__.__name__
    return InputError("check_gl_context", "backend", f"{backend}: cannot create an "
                      f"off-screen OpenGL context ({reason[:300]})")


def check_gl_context() -> None:
    """InputError (one line) unless an off-screen OpenGL context can be made (quick: run it
    before long work).

    Raises:
        InputError: no off-screen context with the active backend (no driver, no display,
            a missing library).
    """
    backend = active_gl_backend()
    try:
        context = mujoco.GLContext(64, 64)
    except Exception as exc:  # no driver, no display, missing library
        raise _context_error(backend, exc) from None
    context.free()


def _font_scale(height: int) -> int:
    if height <= 540:
        return mujoco.mjtFontScale.mjFONTSCALE_100.value
    if height <= 900:
        return mujoco.mjtFontScale.mjFONTSCALE_150.value
    return mujoco.mjtFontScale.mjFONTSCALE_200.value


class StitchRenderer:
    """Renders frames of width x height pixels through the model camera ``camera``.

    Args:
        model: the compiled render scene (shared by all panels).
        mesh_id: id of the tissue mesh to re-upload each panel.
        width: frame width in pixels (all panels together).
        height: frame height in pixels.
        camera: name of a fixed camera of the model.
        shadows: draw shadows and floor reflections (costly with a software renderer such
            as llvmpipe).
        antialias: 4x multisampling of the off-screen buffer (else none).
        inset: with any camera but the close-up, show the close-up in an inset.

    Raises:
        InputError: no off-screen OpenGL context (or MjrContext) can be made.
    """

    def __init__(self, model: mujoco.MjModel, mesh_id: int, width: int, height: int,
                 camera: str, shadows: bool = False, antialias: bool = True,
                 inset: bool = True) -> None:
        self.model = model
        self.mesh_id = mesh_id
        self.width, self.height = int(width), int(height)
        self.shadows = bool(shadows)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        model.vis.quality.offsamples = MULTISAMPLES if antialias else 0
        model.vis.quality.numslices = min(model.vis.quality.numslices, PRIMITIVE_SLICES)
        model.vis.quality.numstacks = min(model.vis.quality.numstacks, PRIMITIVE_STACKS)
        self._gl = None
        self._con: mujoco.MjrContext | None = None
        backend = active_gl_backend()
        try:
            self._gl = mujoco.GLContext(self.width, self.height)
            self._gl.make_current()
            self._con = mujoco.MjrContext(model, _font_scale(self.height))
        except Exception as exc:  # no driver, no display, missing library: one line
            self.close()
            raise _context_error(backend, exc) from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + MAX_USER_GEOMS)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.shadows
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = 0
        self.option.geomgroup[HIDDEN_GEOM_GROUP] = 0
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.camera.fixedcamid = model.camera(camera).id
        self.inset_camera: mujoco.MjvCamera | None = None
        if inset and camera != INSET_CAMERA:
            self.inset_camera = mujoco.MjvCamera()
            self.inset_camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.inset_camera.fixedcamid = model.camera(INSET_CAMERA).id
        self.pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)

    @property
    def context(self) -> mujoco.MjrContext:
        if self._con is None:
            raise RuntimeError("the renderer is closed")
        return self._con

    def viewports(self, count: int) -> list[mujoco.MjrRect]:
        """``count`` panels side by side (equal widths, the last takes the remainder).

        Args:
            count: the number of panels, at least 1.

        Returns:
            One rectangle per panel, pixels, origin bottom-left.
        """
        width = self.width // count
        return [mujoco.MjrRect(k * width, 0, width if k < count - 1
                               else self.width - k * width, self.height)
                for k in range(count)]

    def render(self, panels: Sequence[Panel], segmentation: bool = False) -> NDArray:
        """The frame as (height, width, 3) uint8 RGB, rows top to bottom.

        Args:
            panels: one ``Panel`` per result, left to right.
            segmentation: render segmentation instead of colour.

        Returns:
            (height, width, 3) uint8 RGB, rows top to bottom; with ``segmentation``
            (height, width, 2) int32 (object id, object type) per pixel, -1 for the
            background and for decorations (no 2D overlay).
        """
        con = self.context
        self._gl.make_current()
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segmentation
        self.scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segmentation
        lookups = []
        closeup = self.camera.fixedcamid == self.model.camera(INSET_CAMERA).id
        for viewport, panel in zip(self.viewports(len(panels)), panels, strict=True):
            layout = self.layout(viewport, panel.title is not None)
            # the forceps' arm only in the panels of a plan with a grasp; the table and the
            # arms' links not in the close-up
            self.option.geomgroup[GRASPER_GEOM_GROUP] = int(panel.view.shows_grasper)
            self.option.geomgroup[TABLE_GEOM_GROUP] = int(not closeup)
            self.option.geomgroup[GRASPER_LINK_GEOM_GROUP] = int(
                panel.view.shows_grasper and not closeup)
            data = panel.view.apply(panel.state)
            mujoco.mjr_uploadMesh(self.model, con, self.mesh_id)
            mujoco.mjv_updateScene(self.model, data, self.option, None, self.camera,
                                   mujoco.mjtCatBit.mjCAT_ALL.value, self.scene)
            model_geoms = self.scene.ngeom
            panel.view.decorate(panel.state, self.scene)
            if segmentation:
                lookups.append(self._segment_lookup(model_geoms))
            # the panel outside the 3D view: the strip's colour (segment id 0: background)
            fill(viewport, (0.0, 0.0, 0.0, 1.0) if segmentation else STRIP_BACKGROUND_RGBA)
            mujoco.mjr_render(layout.scene, self.scene, con)
            if not segmentation:
                if self.inset_camera is not None:
                    self._render_inset(panel, data, viewport)
                self.annotate(panel, viewport)
        mujoco.mjr_readPixels(self.pixels, None, mujoco.MjrRect(0, 0, self.width, self.height),
                              con)
        rgb = np.flipud(self.pixels)
        if not segmentation:
            return rgb.copy()
        ids = (rgb[..., 0].astype(np.int64) + (rgb[..., 1].astype(np.int64) << 8)
               + (rgb[..., 2].astype(np.int64) << 16))
        out = np.full((self.height, self.width, 2), -1, dtype=np.int32)
        for viewport, lookup in zip(self.viewports(len(panels)), lookups, strict=True):
            cols = slice(viewport.left, viewport.left + viewport.width)
            out[:, cols] = lookup[np.clip(ids[:, cols], 0, len(lookup) - 1)]
        return out

    def layout(self, viewport: mujoco.MjrRect, titled: bool) -> PanelLayout:
        """The panel's title bar, 3D view and info strip (``overlay.panel_layout``).

        Args:
            viewport: the panel, pixels.
            titled: with a title bar.

        Returns:
            The ``PanelLayout``.
        """
        return panel_layout(viewport, int(self.context.charHeight), titled)

    def scene_aspect(self, count: int, titled: bool) -> float:
        """Width / height of the 3D view of each of ``count`` panels side by side.

        Args:
            count: the number of panels.
            titled: the panels have title bars.

        Returns:
            The aspect ratio of the first panel's 3D view.
        """
        scene = self.layout(self.viewports(count)[0], titled).scene
        return scene.width / scene.height

    def inset_viewport(self, viewport: mujoco.MjrRect) -> mujoco.MjrRect:
        """The picture-in-picture rectangle: bottom left of the 3D view, INSET_FRACTION of
        the panel width, 4:3.

        Args:
            viewport: the panel, pixels.

        Returns:
            The inset's rectangle, pixels, origin bottom-left.
        """
        width = int(INSET_FRACTION * viewport.width)
        height = int(0.75 * width)
        bottom = self.layout(viewport, False).scene.bottom + 8
        return mujoco.MjrRect(viewport.left + 8, bottom, width, height)

    def _render_inset(self, panel: Panel, data: mujoco.MjData, viewport: mujoco.MjrRect) -> None:
        """The close-up camera in a framed inset (the overview's tissue is a few pixels)."""
        rect = self.inset_viewport(viewport)
        frame = mujoco.MjrRect(rect.left - 2, rect.bottom - 2, rect.width + 4, rect.height + 4)
        mujoco.mjr_rectangle(frame, 0.9, 0.9, 0.9, 1.0)
        hidden = (TABLE_GEOM_GROUP, GRASPER_LINK_GEOM_GROUP)
        shown = [self.option.geomgroup[g] for g in hidden]
        for group in hidden:
            self.option.geomgroup[group] = 0
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.inset_camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self.scene)
        for group, value in zip(hidden, shown, strict=True):
            self.option.geomgroup[group] = value
        panel.view.decorate(panel.state, self.scene)
        mujoco.mjr_render(rect, self.scene, self.context)

    def _segment_lookup(self, model_geoms: int) -> NDArray[np.int32]:
        """segment colour -> (objid, objtype) for the scene's model geoms (0: background)."""
        lookup = np.full((self.scene.ngeom + 1, 2), -1, dtype=np.int32)
        for k in range(model_geoms):
            geom = self.scene.geoms[k]
            if geom.segid >= 0:
                lookup[geom.segid + 1] = (geom.objid, geom.objtype)
        return lookup

    def annotate(self, panel: Panel, viewport: mujoco.MjrRect) -> None:
        """The panel's 2D overlay: title bar, info strip (state, marker key, colour scale)
        and the separator from the panel on its left.

        Args:
            panel: the panel's view, state and title.
            viewport: the panel, pixels.
        """
        con = self.context
        layout = self.layout(viewport, panel.title is not None)
        if layout.title is not None:
            title = panel.title
            if text_width(con, title) + 8 > viewport.width:  # a narrow panel: the numbers
                title = title.replace("exit error ", "")
            draw_title(con, layout.title, title)
        room = strip_text_width(con, viewport.width)
        lines = panel.view.text(panel.state)
        if max(text_width(con, line) for line in lines) > room:
            lines = panel.view.text(panel.state, short=True)
        key = next((k for k in KEYS if text_width(con, k) <= room), SHORT_KEY)
        draw_strip(con, layout.strip, lines, key, panel.view.colour_max_mm)
        if viewport.left > 0:
            draw_separator(viewport)

    def gl_renderer(self) -> str:
        """The OpenGL renderer string (e.g. 'llvmpipe (LLVM ...)' or the GPU's name)."""
        self._gl.make_current()
        from OpenGL import GL  # PyOpenGL: MuJoCo's EGL and OSMesa contexts use it

        return GL.glGetString(GL.GL_RENDERER).decode(errors="replace")

    def close(self) -> None:
        """Free the MjrContext and the OpenGL context (idempotent)."""
        if self._con is not None:
            if self._gl is not None:
                self._gl.make_current()
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> StitchRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
