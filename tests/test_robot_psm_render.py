"""Rendered frames with the dVRK PSM: the shaft is seen passing through its port marker."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from stitchsim.render.camera import CameraView
from stitchsim.render.settings import RenderSettings
from stitchsim.render.video import open_renderer, panels_at, prepare_views
from stitchsim.robot.config import with_arm_kind
from tests.render_support import unplanned_3x10

SIZE = (640, 480)
GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)


@pytest.fixture(scope="module")
def psm_overview():
    result = unplanned_3x10()
    result = dataclasses.replace(
        result, scenario=result.scenario.replace(
            robot=with_arm_kind(result.scenario.robot, "psm")))
    settings = RenderSettings(width=SIZE[0], height=SIZE[1], camera="overview")
    prepared = prepare_views([result], settings)
    with open_renderer(prepared, settings) as renderer:
        renderer.inset_camera = None  # the main view only
        yield result, prepared, renderer


def test_overview_shows_the_shaft_on_both_sides_of_the_port(psm_overview):
    """At the middle of the stitch the pixel of the RCM shows the port ring, and points on
    the shaft axis 40 mm before and after the RCM show a shaft capsule."""
    result, prepared, renderer = psm_overview
    step = 0.5 * len(result.steps)
    scene = prepared.scene
    model = scene.model
    assert scene.joint_names[2] == "outer_insertion"
    data = prepared.views[0].apply(prepared.views[0].state_at(step))
    rect = renderer.layout(renderer.viewports(1)[0], titled=True).scene  # the 3D view
    camera = CameraView.from_model(model, data, "overview", rect.width, rect.height)
    rcm = data.site_xpos[model.site("rcm").id]
    wrist = data.xpos[model.body("outer_roll_link").id]
    axis = (wrist - rcm) / np.linalg.norm(wrist - rcm)
    pixels, depth = camera.project(np.array([rcm - 0.04 * axis, rcm, rcm + 0.04 * axis]))
    pixels += [rect.left, SIZE[1] - rect.bottom - rect.height]
    assert (depth > 0).all()
    segments = renderer.render(panels_at(prepared, step), segmentation=True)
    shafts = {g for g in range(model.ngeom) if model.geom(g).name.startswith("shaft_")}
    shown = []
    for column, row in pixels.astype(int):
        assert 0 <= column < SIZE[0] and 0 <= row < SIZE[1]
        objid, objtype = segments[row, column]
        assert objtype == GEOM
        shown.append(int(objid))
    assert shown[0] in shafts and shown[2] in shafts, [model.geom(i).name for i in shown]
    assert shown[1] == model.geom("port").id, model.geom(shown[1]).name
    image = renderer.render(panels_at(prepared, step))
    assert image.reshape(-1, 3).std(axis=0).min() > 10.0
