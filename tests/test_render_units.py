"""Render building blocks without frames: timeline, settings, colours, fields, exit estimate,
the mesh topology and the camera projection."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from stitchsim.errors import InputError
from stitchsim.render.camera import CameraView
from stitchsim.render.colormap import colours, nice_upper_bound, texture_coordinate, texture_rgb
from stitchsim.render.exit_estimate import exit_crossing_mm, exit_side_samples
from stitchsim.render.field import FieldHistory, displacement_history, held_history
from stitchsim.render.settings import RenderSettings, parse_size
from stitchsim.render.timeline import Timeline
from stitchsim.render.tissue_mesh import TissueMesh, tissue_grid
from stitchsim.robot.frames import TissueFrame
from tests.render_support import ROOT, unplanned_3x10


@pytest.fixture(scope="module")
def result():
    return unplanned_3x10()


# ------------------------------------------------------------------ timeline
@pytest.mark.parametrize("steps, per_step", [(25, 1), (25, 4), (3, 7)])
def test_timeline_frame_count_and_steps(steps, per_step):
    timeline = Timeline(steps, per_step)
    s = timeline.steps()
    assert timeline.n_frames == steps * per_step == len(s)
    assert s[0] == pytest.approx(1.0 / per_step)
    assert s[-1] == pytest.approx(steps)
    assert np.all(np.diff(s) > 0)
    # every step k is reached exactly by frame k F - 1
    assert np.allclose(s[per_step - 1::per_step], np.arange(1, steps + 1))


# ------------------------------------------------------------------ settings
def test_parse_size_accepts_wxh():
    assert parse_size("640x480") == (640, 480)
    assert parse_size(" 1280X720 ") == (1280, 720)


@pytest.mark.parametrize("text", ["640", "640x", "x480", "640*480", "640x480x3", "-640x480",
                                  "641x480", "640x481", "32x32", "8192x480", ""])
def test_parse_size_rejects(text):
    with pytest.raises(InputError) as info:
        parse_size(text)
    assert info.value.source in ("parse_size", "check_size")


@pytest.mark.parametrize("kwargs, problem", [({"camera": "top"}, "must be one of"),
                                             ({"fps": 0}, "must be in [1, 240]"),
                                             ({"frames_per_step": 0}, "must be in [1, 100]"),
                                             ({"magnify": 0.5}, "must be in [1, 100]"),
                                             ({"magnify": float("nan")}, "must be finite")])
def test_settings_reject(kwargs, problem):
    """The library names its parameter; the CLI words it as the option (test_cli.py)."""
    with pytest.raises(InputError) as info:
        RenderSettings(**kwargs)
    (field,) = kwargs
    assert (info.value.source, info.value.field) == ("RenderSettings", field)
    assert problem in info.value.problem


# ------------------------------------------------------------------- colours
def test_colormap_texture_and_bounds():
    rgb = colours(np.linspace(0, 1, 50))
    luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(luminance) > 0)  # viridis brightens monotonically
    assert len(texture_rgb(256)) % (256 * 3) == 0
    u = texture_coordinate([0.0, 1.0, -1.0, 2.0])
    assert u[0] == pytest.approx(0.5 / 256) and u[1] == pytest.approx(255.5 / 256)
    assert u[2] == u[0] and u[3] == u[1]
    assert nice_upper_bound(5.68) == 6.0
    assert nice_upper_bound(0.031) == pytest.approx(0.04)
    assert nice_upper_bound(2.5) == 2.5
    assert nice_upper_bound(0.0) == 1.0


# -------------------------------------------------------------------- fields
def test_displacement_history_matches_result(result):
    points = np.array([[10.0, 30.0], [25.0, 20.0], [60.0, 5.0], [0.0, 0.0]])
    history = displacement_history(result, points)
    assert history.shape == (result.displacement_field.n_steps + 1, len(points), 2)
    for step in (0, 1, len(result.steps) // 2, len(result.steps)):
        assert np.allclose(history[step], result.displacement(points, step=step), atol=1e-12)
    assert np.all(history[0] == 0.0)


def test_field_history_interpolates_linearly(result):
    field = FieldHistory(result, np.array([[20.0, 28.0], [30.0, 25.0]]))
    k = 7
    assert np.allclose(field.at(k + 0.25),
                       0.75 * field.history_mm[k] + 0.25 * field.history_mm[k + 1])
    assert np.allclose(field.at(-3.0), field.history_mm[0])
    assert np.allclose(field.at(1e6), field.history_mm[-1])
    assert field.max_magnitude_mm() > 1.0  # the unplanned 3x10 stitch moves the tissue by mm


def test_exit_estimate_reproduces_the_result(result):
    """On the surface as the needle holds it (over the wire, the default), as the insertion
    finds the exit; the material points' crossing lies 0.1 mm away on the grazing 3x10."""
    sc = result.scenario
    samples = exit_side_samples(sc.bite.centre_x_mm, sc.needle.radius_mm, sc.bite.turn_sign,
                                sc.tissue.width_mm, sc.tissue.height_mm)
    radius = sc.needle.track_hold_radius_mm
    assert radius > 0
    u = held_history(result, samples, radius)[len(result.steps)]
    s_star = exit_crossing_mm(samples, u, result.steps[-1].centre_mm, sc.needle.radius_mm)
    assert s_star == pytest.approx(result.exit_point_mm[0], abs=2e-3)
    held = FieldHistory(result, samples, hold_radius_mm=radius)
    assert np.array_equal(held.at(len(result.steps)), u)
    at_points = result.displacement(samples, step=len(result.steps))
    other = exit_crossing_mm(samples, at_points, result.steps[-1].centre_mm,
                             sc.needle.radius_mm)
    assert abs(other - result.exit_point_mm[0]) > 0.05
    assert abs(s_star - result.desired_exit_mm[0]) == pytest.approx(result.exit_error_mm,
                                                                    abs=2e-3)
    # undeformed: the circle leaves the surface exactly at the desired exit
    s0 = exit_crossing_mm(samples, np.zeros_like(samples), np.array([sc.bite.centre_x_mm,
                                                                      sc.tissue.height_mm]),
                          sc.needle.radius_mm)
    assert s0 == pytest.approx(result.desired_exit_mm[0], abs=1e-3)


# ---------------------------------------------------------------------- mesh
def test_grid_is_fine_around_the_bite(result):
    sc = result.scenario
    grid = tissue_grid(sc)
    assert grid.x_mm[0] == 0.0 and grid.x_mm[-1] == sc.tissue.width_mm
    assert grid.y_mm[0] == 0.0 and grid.y_mm[-1] == sc.tissue.height_mm
    near = np.abs(grid.x_mm - sc.bite.centre_x_mm) < sc.needle.radius_mm
    assert np.max(np.diff(grid.x_mm[near])) <= 0.5 + 1e-9
    assert np.max(np.diff(grid.x_mm)) <= 2.5 + 1e-9
    assert np.min(np.diff(grid.x_mm)) >= 0.25 - 1e-9
    assert grid.lines(), "material grid lines around the bite"


def test_mesh_faces_point_outward(result):
    sc = result.scenario
    grid = tissue_grid(sc)
    mesh = TissueMesh(grid, sc.tissue.thickness_mm)
    v = mesh.vertices_mm(grid.points_mm)
    tri = v[mesh.faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = np.array([sc.tissue.width_mm / 2, sc.tissue.height_mm / 2,
                       -sc.tissue.thickness_mm / 4])
    block = np.flatnonzero(mesh.faces.max(axis=1) < 2 * mesh.n_grid)
    outward = np.einsum("ij,ij->i", normals[block], tri[block].mean(axis=1) - centre)
    assert np.all(outward > 0), "block faces wind counter-clockwise seen from outside"
    ribbons = np.setdiff1d(np.arange(len(mesh.faces)), block)
    assert np.all(normals[ribbons, 2] > 0), "grid lines face the cameras (+n_t)"


# -------------------------------------------------------------------- camera
def test_camera_projection_matches_mujoco_camera_frame():
    model = mujoco.MjModel.from_xml_string("""
        <mujoco><worldbody>
          <camera name="c" pos="0.3 -1 0.5" xyaxes="1 0.2 0 -0.1 0.3 1" fovy="40"/>
        </worldbody></mujoco>""")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    view = CameraView.from_model(model, data, "c", 640, 480)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = 0
    head, forward, up, right = (np.zeros(3) for _ in range(4))
    mujoco.mjv_cameraFrame(head, forward, up, right, data, cam)
    assert np.allclose(view.position_m, head)
    pixels, depth = view.project(np.array([head + 2.0 * forward,
                                           head + 2.0 * forward + 0.1 * right,
                                           head + 2.0 * forward + 0.1 * up]))
    assert np.allclose(pixels[0], [320.0, 240.0])
    assert pixels[1, 0] > 320.0 and pixels[1, 1] == pytest.approx(240.0)
    assert pixels[2, 1] < 240.0 and pixels[2, 0] == pytest.approx(320.0)
    f = 240.0 / np.tan(np.radians(20.0))
    assert pixels[1, 0] - 320.0 == pytest.approx(f * 0.1 / 2.0)
    assert np.allclose(depth, 2.0)


def test_tissue_frame_from_scene_matches_mesh_geom(result):
    """The mesh is placed through frames.py: bind() finds it where the tissue frame says."""
    from stitchsim.render.arm import build_render_scene

    sc = result.scenario
    t = sc.tissue
    mesh = TissueMesh(tissue_grid(sc), t.thickness_mm)

    def edit(spec):
        bench = spec.body("bench")
        mesh.add_to_spec(spec, TissueFrame.from_pose(bench.pos, bench.quat, t.width_mm,
                                                     t.height_mm, t.thickness_mm))

    scene = build_render_scene(result, edit)
    data = mujoco.MjData(scene.model)
    mujoco.mj_kinematics(scene.model, data)
    mesh.bind(scene.model, data)
    m = scene.model
    adr, n = m.mesh_vertadr[mesh.mesh_id], m.mesh_vertnum[mesh.mesh_id]
    geom = m.geom("render_tissue").id
    world = data.geom_xpos[geom] + m.mesh_vert[adr:adr + n] @ data.geom_xmat[geom].reshape(3, 3).T
    expected = scene.frame.points3_to_world(mesh.vertices_mm(mesh.grid.points_mm))
    assert np.abs(world - expected).max() < 1e-6  # m (float32 mesh vertices)


def test_forceps_blades_replace_the_box_jaws():
    """The render scene draws each forceps jaw as a thin blade that tapers to its tip, in
    the box jaw's place (the boxes are hidden; the physics scenes keep them)."""
    from stitchsim.render.renderer import BLADE_TIP_FRACTION, add_forceps_blades
    from stitchsim.render.tissue_mesh import HIDDEN_GEOM_GROUP
    from stitchsim.robot.forceps import GRASPER_GEOM_GROUP, JAW_DEPTH_MM, JAW_TOP_MM
    from stitchsim.robot.scene import build_scenario_scene
    from stitchsim.scenario import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "countertraction" / "block_3x10.toml")
    model = build_scenario_scene(scenario, grasp_width_mm=3.0,
                                 edit_spec=add_forceps_blades).model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body = model.body("forceps").id
    for name in ("near", "far"):
        jaw, blade = model.geom(f"grasp_jaw_{name}"), model.geom(f"render_blade_{name}")
        assert model.geom_group[jaw.id] == HIDDEN_GEOM_GROUP
        assert model.geom_group[blade.id] == GRASPER_GEOM_GROUP
        assert model.geom_contype[blade.id] == 0 and model.geom_conaffinity[blade.id] == 0
        mesh = model.geom_dataid[blade.id]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        world = (data.geom_xpos[blade.id]
                 + model.mesh_vert[start:start + count] @ data.geom_xmat[blade.id].reshape(3, 3).T)
        local = (world - data.xpos[body]) @ data.xmat[body].reshape(3, 3)  # forceps frame, m
        half = model.geom_size[jaw.id]
        assert np.allclose(sorted({round(v, 9) for v in local[:, 1]}),
                           [-JAW_DEPTH_MM * 1e-3, JAW_TOP_MM * 1e-3], atol=1e-9)
        top = local[:, 1] > 0
        assert np.allclose(np.abs(local[top, 0]), half[0], atol=1e-9)
        assert np.allclose(np.abs(local[~top, 0]), BLADE_TIP_FRACTION * half[0], atol=1e-9)
        assert np.allclose(np.abs(local[:, 2] - model.geom_pos[jaw.id][2]), half[2], atol=1e-9)
