"""Rendered frames of the unplanned 3 x 10 cm stitch: motion, the needle where the camera
matrices put it, a tissue that deforms, side-by-side panels."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from stitchsim.render.camera import CameraView
from stitchsim.render.renderer import ARM_LINK_GEOM_GROUP
from stitchsim.render.settings import RenderSettings
from stitchsim.render.tissue_mesh import MESH_NAME
from stitchsim.render.video import open_renderer, panels_at, prepare_views
from tests.render_support import unplanned_3x10

SIZE = (640, 480)
GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)


@pytest.fixture(scope="module")
def result():
    return unplanned_3x10()


@pytest.fixture(scope="module")
def closeup(result):
    settings = RenderSettings(width=SIZE[0], height=SIZE[1], camera="closeup")
    prepared = prepare_views([result], settings)
    with open_renderer(prepared, settings) as renderer:
        yield prepared, renderer


def _frame(closeup, step, segmentation=False):
    prepared, renderer = closeup
    return renderer.render(panels_at(prepared, step), segmentation=segmentation)


def test_frames_are_not_constant(closeup, result):
    first = _frame(closeup, 1.0)
    last = _frame(closeup, float(len(result.steps)))
    for image in (first, last):
        assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8
        assert image.reshape(-1, 3).std(axis=0).min() > 10.0
    assert np.abs(first.astype(int) - last).mean() > 1.0


@pytest.mark.parametrize("step", [0.0, 4.0, 12.5, None])
def test_needle_tip_pixel_shows_the_needle(closeup, result, step):
    prepared, renderer = closeup
    step = float(len(result.steps)) if step is None else step
    view = prepared.views[0]
    state = view.state_at(step)
    data = view.apply(state)
    scene = prepared.scene
    rect = renderer.layout(renderer.viewports(1)[0], titled=True).scene  # the 3D view
    camera = CameraView.from_model(scene.model, data, "closeup", rect.width, rect.height)
    pixels, depth = camera.project(data.site_xpos[scene.needle_tip_site])
    column, row = pixels[0] + [rect.left, SIZE[1] - rect.bottom - rect.height]
    assert depth[0] > 0 and 0 <= column < SIZE[0] and 0 <= row < SIZE[1]
    col, r = int(column), int(row)
    segments = _frame(closeup, step, segmentation=True)
    needle_geoms = set(np.flatnonzero(scene.model.geom_bodyid == scene.needle_body).tolist())
    objid, objtype = segments[r, col]
    assert objtype == GEOM and int(objid) in needle_geoms, (
        f"pixel ({col}, {r}) shows {scene.model.geom(int(objid)).name if objid >= 0 else None}")
    rgb = _frame(closeup, step)[r, col].astype(int)
    # the needle is brushed steel: bright and grey, unlike any viridis tissue colour
    assert rgb.min() > 110 and rgb.max() - rgb.min() < 45, rgb
    needle_pixels = np.isin(segments[..., 0], list(needle_geoms)) & (segments[..., 1] == GEOM)
    needle_rgb = np.median(_frame(closeup, step)[needle_pixels].astype(float), axis=0)
    assert np.abs(rgb - needle_rgb).max() < 60


def test_tissue_pixels_change_over_the_stitch(closeup, result):
    prepared, _ = closeup
    mesh_geom = prepared.scene.model.geom(MESH_NAME).id
    seg_first = _frame(closeup, 0.0, segmentation=True)
    seg_last = _frame(closeup, float(len(result.steps)), segmentation=True)
    tissue_first = (seg_first[..., 1] == GEOM) & (seg_first[..., 0] == mesh_geom)
    tissue_last = (seg_last[..., 1] == GEOM) & (seg_last[..., 0] == mesh_geom)
    assert tissue_first.mean() > 0.2 and tissue_last.mean() > 0.2
    assert (tissue_first ^ tissue_last).mean() > 0.01, "the block moves in the image"
    both = tissue_first & tissue_last
    first = _frame(closeup, 0.0).astype(int)
    last = _frame(closeup, float(len(result.steps))).astype(int)
    assert np.abs(first[both] - last[both]).mean() > 10.0, "the colours follow |u|"


def test_magnified_deformation_moves_the_tissue_further(result):
    images = []
    for magnify in (1.0, 4.0):
        settings = RenderSettings(width=320, height=240, camera="closeup", magnify=magnify)
        prepared = prepare_views([result], settings)
        with open_renderer(prepared, settings) as renderer:
            images.append(renderer.render(panels_at(prepared, float(len(result.steps))),
                                          segmentation=True))
        state = prepared.views[0].state_at(len(result.steps))
        assert np.allclose(state.grid_mm - prepared.mesh.grid.points_mm,
                           magnify * prepared.views[0].grid_field.at(len(result.steps)))
    assert (images[0][..., 0] != images[1][..., 0]).mean() > 0.02


def _rows(rect, height):
    """numpy rows and columns of an MjrRect (origin bottom-left) in a frame ``height`` tall."""
    top = height - rect.bottom - rect.height
    return slice(top, top + rect.height), slice(rect.left, rect.left + rect.width)


def test_side_by_side_has_two_labelled_panels(result):
    # same stitch, another label, much longer than the left one's
    planned = dataclasses.replace(result, plan="fake-plan-with-a-long-name")
    settings = RenderSettings(width=800, height=240, camera="closeup")
    prepared = prepare_views([result, planned], settings)
    with open_renderer(prepared, settings) as renderer:
        panels = panels_at(prepared, 3.0)
        assert [p.title.split(":")[0] for p in panels] == ["plan none",
                                                           "plan fake-plan-with-a-long-name"]
        image = renderer.render(panels)
        segments = renderer.render(panels, segmentation=True)
        titles = [renderer.layout(v, titled=True).title for v in renderer.viewports(2)]
        scene_rect = renderer.layout(renderer.viewports(2)[0], titled=True).scene
    mesh_geom = prepared.scene.model.geom(MESH_NAME).id
    tissue = segments[..., 0] == mesh_geom
    assert tissue[:, :400].mean() > 0.1 and tissue[:, 400:].mean() > 0.1
    # both titles in one font: bars of one height, text rows of one extent
    assert titles[0].height == titles[1].height and titles[0].bottom == titles[1].bottom
    extents = []
    for rect in titles:
        rows, cols = _rows(rect, 240)
        cols = slice(cols.start + 4, cols.stop)  # not the separator on the left edge
        bright = np.flatnonzero((image[rows, cols].min(axis=2) > 200).any(axis=1))
        extents.append((bright.min(), bright.max()))
    assert extents[0] == extents[1], extents
    # the same stitch in both halves: the same 3D view (the strip's texts differ in the
    # plan-dependent text only: none here)
    rows, _ = _rows(scene_rect, 240)
    assert np.abs(image[rows, :400].astype(int) - image[rows, 400:]).mean() < 2.0


@pytest.mark.parametrize("step", [0.0, 12.5, None])
def test_overlay_changes_no_tissue_pixel(closeup, result, step):
    """The title bar and the info strip lie outside the 3D view: drawing them changes no
    pixel where the segmentation shows the tissue, and the tissue's pixels all lie in the
    3D view."""
    prepared, renderer = closeup
    step = float(len(result.steps)) if step is None else step
    panels = panels_at(prepared, step)
    segments = renderer.render(panels, segmentation=True)
    with_overlay = renderer.render(panels)
    annotate = renderer.annotate
    renderer.annotate = lambda *args: None
    try:
        without = renderer.render(panels)
    finally:
        renderer.annotate = annotate
    mesh_geom = prepared.scene.model.geom(MESH_NAME).id
    tissue = (segments[..., 0] == mesh_geom) & (segments[..., 1] == GEOM)
    assert tissue.mean() > 0.2
    changed = (with_overlay != without).any(axis=2)
    assert changed.mean() > 0.05, "the overlay is drawn"
    assert not (changed & tissue).any()
    layout = renderer.layout(renderer.viewports(1)[0], titled=True)
    rows, cols = _rows(layout.scene, SIZE[1])
    inside = np.zeros_like(tissue)
    inside[rows, cols] = True
    assert not (tissue & ~inside).any()
    for rect in (layout.title, layout.strip):
        rows, cols = _rows(rect, SIZE[1])
        assert not inside[rows, cols].any()


def test_closeup_hides_the_arm_links(closeup, result):
    """The close-up shows the needle driver and the needle but none of the arm's links
    (out of focus next to the camera); the overview keeps them."""
    prepared, renderer = closeup
    model = prepared.scene.model
    links = np.flatnonzero(model.geom_group == ARM_LINK_GEOM_GROUP)
    names = {model.geom(int(g)).name for g in links}
    assert {"link7_flange_housing", "link2_upper_arm", "driver_adapter"} <= names
    assert not any(name.startswith(("needle_", "jaw_")) for name in names)
    for step in (0.0, 0.5 * len(result.steps), float(len(result.steps))):
        segments = _frame(closeup, step, segmentation=True)
        shown = set(segments[..., 0][segments[..., 1] == GEOM].tolist())
        assert not shown & set(links.tolist())
        assert shown & set(np.flatnonzero(model.geom_bodyid == prepared.scene.needle_body))


def test_overview_has_the_closeup_inset(result):
    settings = RenderSettings(width=640, height=480, camera="overview")
    prepared = prepare_views([result], settings)
    with open_renderer(prepared, settings) as renderer:
        with_inset = renderer.render(panels_at(prepared, 5.0))
        rect = renderer.inset_viewport(renderer.viewports(1)[0])
        renderer.inset_camera = None
        without = renderer.render(panels_at(prepared, 5.0))
    rows = slice(480 - rect.bottom - rect.height, 480 - rect.bottom)
    cols = slice(rect.left, rect.left + rect.width)
    assert np.abs(with_inset[rows, cols].astype(int) - without[rows, cols]).mean() > 10.0
