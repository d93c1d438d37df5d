"""The MJCF arm against the Franka datasheet, the needle driver geometry, the scene builder,
the needle built from the scenario, and the shipped / written MJCF scenes."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stitchsim.errors import InputError
from stitchsim.robot.config import RobotConfig
from stitchsim.robot.needle_model import NeedleGeometry
from stitchsim.robot.scene import (
    DEFAULT_SCENARIO_FILE,
    SCENE_FILE,
    build_scenario_scene,
    build_scene,
    write_scene_xml,
)
from stitchsim.robot.scene_common import ARM_FILE, TissueBlock
from stitchsim.scenario import DEFAULT_THICKNESS_MM, load_scenario

# Franka Control Interface docs, "Robot and interface specifications"
# (frankaemika.github.io/docs/control_parameters.html): DH table (Craig), Limits for Panda.
DH_A_D_ALPHA = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
]
FLANGE_D = 0.107
Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
DQ_MAX = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]
TAU_MAX = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
ROOT = Path(__file__).resolve().parents[1]
SH = NeedleGeometry()  # the scenario default: R 8.88 mm, 1/2 circle, 0.66 mm wire
CT1 = NeedleGeometry(radius_mm=36.0 / math.pi, arc_rad=math.pi, wire_diameter_mm=0.97)
LINKS = [f"link{i}" for i in range(1, 8)]


@pytest.fixture(scope="module")
def arm() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(ARM_FILE))


def modified_dh(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d), 4x4."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def test_joint_ranges_equal_datasheet(arm: mujoco.MjModel) -> None:
    names = [f"joint{i}" for i in range(1, 8)]
    ranges = np.array([arm.joint(name).range for name in names])
    np.testing.assert_array_equal(ranges[:, 0], Q_MIN)
    np.testing.assert_array_equal(ranges[:, 1], Q_MAX)
    assert all(arm.joint(name).limited for name in names)


def test_actuators_are_position_servos_with_datasheet_limits(arm: mujoco.MjModel) -> None:
    assert arm.nu == 7
    np.testing.assert_array_equal(arm.actuator_ctrlrange[:, 0], Q_MIN)
    np.testing.assert_array_equal(arm.actuator_ctrlrange[:, 1], Q_MAX)
    np.testing.assert_array_equal(arm.actuator_forcerange[:, 1], TAU_MAX)
    np.testing.assert_array_equal(arm.actuator_forcerange[:, 0], -np.array(TAU_MAX))
    np.testing.assert_array_equal(arm.jnt_actfrcrange[:, 1], TAU_MAX)
    kp = arm.actuator_gainprm[:, 0]
    assert np.all(kp > 0)
    np.testing.assert_array_equal(arm.actuator_biasprm[:, 1], -kp)  # position servo
    np.testing.assert_array_equal(arm.numeric("joint_velocity_limit").data, DQ_MAX)


def test_body_offsets_equal_dh_parameters(arm: mujoco.MjModel) -> None:
    for (a, d, alpha), link in zip(DH_A_D_ALPHA, LINKS, strict=True):
        body = arm.body(link)
        np.testing.assert_allclose(
            body.pos, [a, -math.sin(alpha) * d, math.cos(alpha) * d], atol=1e-12
        )
        expected_quat = [math.cos(alpha / 2), math.sin(alpha / 2), 0.0, 0.0]
        np.testing.assert_allclose(body.quat, expected_quat, atol=1e-7)
    np.testing.assert_allclose(arm.body("flange").pos, [0.0, 0.0, FLANGE_D], atol=1e-12)


def test_forward_kinematics_match_dh_chain(arm: mujoco.MjModel) -> None:
    data = mujoco.MjData(arm)
    rng = np.random.default_rng(7)
    flange = arm.site("flange").id
    for _ in range(5):
        q = rng.uniform(Q_MIN, Q_MAX)
        data.qpos[:] = q
        mujoco.mj_kinematics(arm, data)
        transform = np.eye(4)
        for (a, d, alpha), theta in zip(DH_A_D_ALPHA, q, strict=True):
            transform = transform @ modified_dh(a, d, alpha, theta)
        transform = transform @ modified_dh(0.0, FLANGE_D, 0.0, 0.0)
        np.testing.assert_allclose(data.site_xpos[flange], transform[:3, 3], atol=1e-9)
        np.testing.assert_allclose(
            data.site_xmat[flange].reshape(3, 3), transform[:3, :3], atol=1e-9
        )


def test_link_masses_from_menagerie(arm: mujoco.MjModel) -> None:
    masses = [arm.body(link).mass[0] for link in LINKS]
    np.testing.assert_allclose(
        masses, [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522]
    )


def _home_sites(model: mujoco.MjModel, names) -> tuple[mujoco.MjData, dict[str, np.ndarray]]:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_kinematics(model, data)
    return data, {name: data.site_xpos[model.site(name).id].copy() for name in names}


NEEDLE_SITES = ("flange", "needle_centre", "needle_tip", "needle_grasp", "needle_swage")


def test_arm_file_has_jaws_but_no_needle(arm: mujoco.MjModel) -> None:
    arm.body("jaws")
    assert mujoco.mj_name2id(arm, mujoco.mjtObj.mjOBJ_BODY, "needle") == -1


@pytest.mark.parametrize("needle", [SH, CT1], ids=["SH", "CT-1"])
def test_needle_is_held_like_a_needle_driver(needle: NeedleGeometry) -> None:
    model = build_scene(needle=needle).model
    radius = needle.radius_mm * 1e-3
    data, site = _home_sites(model, NEEDLE_SITES)
    shaft_axis = data.site_xmat[model.site("flange").id].reshape(3, 3)[:, 2]
    needle_axis = data.site_xmat[model.site("needle_centre").id].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(needle_axis, shaft_axis, atol=1e-9)  # plane perpendicular to shaft
    # The shaft axis passes through the grasp point; the centre is R off the axis.
    to_grasp = site["needle_grasp"] - site["flange"]
    assert np.linalg.norm(to_grasp - (to_grasp @ shaft_axis) * shaft_axis) < 1e-8
    assert 0.15 <= to_grasp @ shaft_axis <= 0.2
    to_centre = site["needle_centre"] - site["flange"]
    off_axis = np.linalg.norm(to_centre - (to_centre @ shaft_axis) * shaft_axis)
    assert off_axis == pytest.approx(radius, abs=1e-8)
    for name in ("needle_tip", "needle_grasp", "needle_swage"):
        assert np.linalg.norm(site[name] - site["needle_centre"]) == pytest.approx(
            radius, abs=1e-9
        )
    grasp_dir = site["needle_grasp"] - site["needle_centre"]
    swage_dir = site["needle_swage"] - site["needle_centre"]
    angle = math.acos(np.clip(grasp_dir @ swage_dir / radius**2, -1.0, 1.0))
    assert angle == pytest.approx(0.35, abs=1e-6)
    # x axis of needle_centre points at the tip
    x_axis = data.site_xmat[model.site("needle_centre").id].reshape(3, 3)[:, 0]
    np.testing.assert_allclose(site["needle_tip"] - site["needle_centre"], radius * x_axis)
    # The jaws close on the wire: their inner faces touch its surface.
    for name in ("jaw_upper", "jaw_lower"):
        jaw = model.geom(name)
        assert abs(jaw.pos[0]) - jaw.size[0] == pytest.approx(0.5e-3 * needle.wire_diameter_mm)


# Today's (before the needle was built from the scenario) models/panda.xml needle, in the
# jaws frame: body pos / quat and its sites, as written in the file.
OLD_NEEDLE_POS = np.array([-0.00888, 0.0, 0.0])
OLD_NEEDLE_QUAT = np.array([0.17410814, 0.0, 0.0, -0.98472654])
OLD_NEEDLE_SITES = {
    "needle_centre": ([0.0, 0.0, 0.0], 1e-9),
    "needle_tip": ([0.00888, 0.0, 0.0], 1e-9),
    "needle_swage": ([-0.00888, 0.0, 0.0], 1e-9),
    "needle_grasp": ([-0.00834163, 0.00304493, 0.0], 1e-8),  # printed to 1e-8 m
}
# The same sites in the world, home posture, as build_scene() (100 x 100 x 40 mm block,
# default placement, clockwise) compiled them before the change, m.
OLD_DEFAULT_WORLD_SITES = {
    "needle_centre": [0.024301561995671517, 0.0010850461129586458, 0.8158471294903269],
    "needle_tip": [0.02404063724045259, 0.001079570022016755, 0.8069709654379593],
    "needle_grasp": [0.027590275004367445, 0.001082191132663808, 0.8240956904918303],
    "needle_swage": [0.024562486750890445, 0.0010905222039005367, 0.8247232935426945],
}


def test_sh_needle_is_where_the_old_mjcf_put_it() -> None:
    model = build_scene().model
    data, site = _home_sites(model, OLD_DEFAULT_WORLD_SITES)
    for name, expected in OLD_DEFAULT_WORLD_SITES.items():
        np.testing.assert_allclose(site[name], expected, rtol=0, atol=1e-9, err_msg=name)
    jaws = model.body("jaws").id
    jaws_pos, jaws_rot = data.xpos[jaws], data.xmat[jaws].reshape(3, 3)
    old_rot = np.empty(9)
    mujoco.mju_quat2Mat(old_rot, OLD_NEEDLE_QUAT / np.linalg.norm(OLD_NEEDLE_QUAT))
    for name, (local, tol) in OLD_NEEDLE_SITES.items():
        in_jaws = jaws_rot.T @ (site[name] - jaws_pos)
        old = OLD_NEEDLE_POS + old_rot.reshape(3, 3) @ np.array(local)
        np.testing.assert_allclose(in_jaws, old, rtol=0, atol=tol, err_msg=name)


def _quat_matrix(quat) -> np.ndarray:
    """Rotation matrix of the quaternion (w, x, y, z), normalised (as MJCF reads it)."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _frame(rotation=None, translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = np.eye(3) if rotation is None else rotation
    out[:3, 3] = translation
    return out


#: models/panda.xml as written: the home posture, the driver's mount on the flange and the
#: jaws on the driver (read here from the file's text, not from a compiled model).
HOME_Q = [0.33, 0.34, 0.03, -1.9, -1.77, 1.8, 0.0]
DRIVER_QUAT = (0.58896, 0.0, 0.0, 0.80817)
JAWS_POS = (0.0, 0.0, 0.18)


def test_the_old_world_sites_agree_with_an_independent_chain() -> None:
    """OLD_DEFAULT_WORLD_SITES were printed from build_scene() itself; here they are derived
    without it: the arm's base pose in the scene, then the FCI DH chain at the home posture,
    the flange, the driver mount and the jaws as panda.xml writes them, and the old MJCF's
    needle pose and sites (numpy only; MuJoCo is used for nothing but the base pose)."""
    text = ARM_FILE.read_text()
    assert 'qpos="0.33 0.34 0.03 -1.9 -1.77 1.8 0"' in text
    assert 'name="driver" childclass="driver" quat="0.58896 0 0 0.80817"' in text
    assert '<body name="jaws" pos="0 0 0.18"' in text
    model = build_scene().model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_kinematics(model, data)
    base = model.body("base").id
    world_T = _frame(data.xmat[base].reshape(3, 3), data.xpos[base])
    for (a, d, alpha), theta in zip(DH_A_D_ALPHA, HOME_Q, strict=True):
        world_T = world_T @ modified_dh(a, d, alpha, theta)
    world_T = (world_T @ modified_dh(0.0, FLANGE_D, 0.0, 0.0)
               @ _frame(_quat_matrix(DRIVER_QUAT)) @ _frame(translation=JAWS_POS)
               @ _frame(_quat_matrix(OLD_NEEDLE_QUAT), OLD_NEEDLE_POS))
    for name, expected in OLD_DEFAULT_WORLD_SITES.items():
        local, tol = OLD_NEEDLE_SITES[name]
        derived = world_T[:3, :3] @ np.array(local) + world_T[:3, 3]
        np.testing.assert_allclose(derived, expected, rtol=0, atol=max(tol, 1e-9),
                                   err_msg=name)


def _wire_ends(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start and end points (needle frame, m) and radii of the needle's capsules."""
    needle = model.body("needle").id
    wires = [g for g in range(model.ngeom) if model.geom_bodyid[g] == needle]
    assert all(model.geom(g).name == f"needle_wire_{i:02d}" for i, g in enumerate(wires))
    assert all(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE for g in wires)
    starts, ends = [], []
    for g in wires:
        axis = np.empty(9)
        mujoco.mju_quat2Mat(axis, model.geom_quat[g])
        half = model.geom_size[g, 1] * axis.reshape(3, 3)[:, 2]
        ends_g = sorted([model.geom_pos[g] - half, model.geom_pos[g] + half],
                        key=lambda p: math.atan2(abs(p[1]), p[0]))
        starts.append(ends_g[0])
        ends.append(ends_g[1])
    return np.array(starts), np.array(ends), model.geom_size[wires, 0]


def test_ct1_needle_is_built_on_its_circle() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "block_10x10.toml").with_values(
        **{"needle.radius_mm": CT1.radius_mm, "needle.wire_diameter_mm": CT1.wire_diameter_mm}
    )
    scene = build_scenario_scene(scenario)
    model = scene.model
    assert scene.needle == CT1
    radius = CT1.radius_mm * 1e-3
    assert scene.needle_radius_m == pytest.approx(radius, abs=1e-12)
    _, site = _home_sites(model, NEEDLE_SITES)
    # Tip and swage of a 1/2 circle are a diameter apart: 2 R = 72 / pi = 22.92 mm.
    tip_to_swage = np.linalg.norm(site["needle_tip"] - site["needle_swage"])
    assert tip_to_swage == pytest.approx(72e-3 / math.pi, abs=1e-9)
    assert tip_to_swage == pytest.approx(22.92e-3, abs=5e-6)
    np.testing.assert_allclose(model.site("needle_tip").pos, [radius, 0.0, 0.0], atol=1e-15)
    starts, ends, wire_radii = _wire_ends(model)
    assert len(starts) == 18
    np.testing.assert_allclose(wire_radii, 0.5 * 0.97e-3)
    # Every capsule end lies on the radius-R circle in the needle plane (z = 0) ...
    for points in (starts, ends):
        np.testing.assert_allclose(np.linalg.norm(points[:, :2], axis=1), radius, atol=1e-12)
        np.testing.assert_allclose(points[:, 2], 0.0, atol=1e-12)
    # ... the capsules join up, from the tip (angle 0) to the swage (angle pi).
    np.testing.assert_allclose(starts[1:], ends[:-1], atol=1e-12)
    np.testing.assert_allclose(starts[0], [radius, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ends[-1], [-radius, 0.0, 0.0], atol=1e-12)
    assert np.all(starts[:, 1] >= -1e-12) and np.all(ends[:, 1] >= -1e-12)
    sh_starts, _, _ = _wire_ends(build_scene().model)
    np.testing.assert_allclose(
        np.linalg.norm(sh_starts[:, :2], axis=1), SH.radius_mm * 1e-3, atol=1e-12
    )


def test_needle_arc_and_grasp_are_checked() -> None:
    quarter = NeedleGeometry(radius_mm=10.0, arc_rad=math.pi / 2)
    model = build_scene(needle=quarter).model
    starts, ends, _ = _wire_ends(model)
    assert len(starts) == 9
    np.testing.assert_allclose(ends[-1], [0.0, 0.01, 0.0], atol=1e-12)
    np.testing.assert_allclose(model.site("needle_swage").pos, [0.0, 0.01, 0.0], atol=1e-12)
    with pytest.raises(InputError, match="grasp_from_swage_rad"):
        build_scene(needle=NeedleGeometry(arc_rad=0.3))
    with pytest.raises(InputError, match="wire_diameter_mm"):
        NeedleGeometry(radius_mm=1.0, wire_diameter_mm=1.0)


def test_scene_has_named_parts() -> None:
    model = mujoco.MjModel.from_xml_path(str(SCENE_FILE))
    for name in ("tissue", "clamp", "table"):
        assert model.geom(name).type == mujoco.mjtGeom.mjGEOM_BOX
    for name in ("overview", "closeup"):
        model.camera(name)
    for name in ("tissue_origin", "flange", *NEEDLE_SITES[1:]):
        model.site(name)
    assert model.nlight >= 1


def _assert_same_model(shipped: mujoco.MjModel, built: mujoco.MjModel, atol: float) -> None:
    """Same named elements at the same places (model arrays and home-posture kinematics)."""
    for kind, count in (
        (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
        (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
        (mujoco.mjtObj.mjOBJ_SITE, "nsite"),
        (mujoco.mjtObj.mjOBJ_CAMERA, "ncam"),
        (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    ):
        names = [mujoco.mj_id2name(built, kind, i) for i in range(getattr(built, count))]
        assert [mujoco.mj_id2name(shipped, kind, i) for i in range(getattr(shipped, count))] \
            == names
    for field in ("body_pos", "body_quat", "body_ipos", "site_pos", "site_quat", "geom_pos",
                  "geom_quat", "geom_size", "cam_pos", "cam_quat", "jnt_range", "key_qpos"):
        np.testing.assert_allclose(getattr(shipped, field), getattr(built, field), rtol=0,
                                   atol=atol, err_msg=field)
    np.testing.assert_allclose(shipped.body_mass, built.body_mass, rtol=1e-9)
    np.testing.assert_allclose(shipped.body_inertia, built.body_inertia, rtol=1e-9, atol=1e-15)
    data = {}
    for label, model in (("shipped", shipped), ("built", built)):
        data[label] = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data[label], model.key("home").id)
        mujoco.mj_kinematics(model, data[label])
    for field in ("xpos", "xmat", "site_xpos", "geom_xpos", "cam_xpos"):
        np.testing.assert_allclose(getattr(data["shipped"], field),
                                   getattr(data["built"], field), rtol=0, atol=atol,
                                   err_msg=field)


def test_shipped_scene_is_what_the_default_scenario_builds(tmp_path, monkeypatch) -> None:
    built = build_scenario_scene(load_scenario(DEFAULT_SCENARIO_FILE))
    monkeypatch.chdir(tmp_path)  # the file stands alone (no includes, no relative files)
    shipped = mujoco.MjModel.from_xml_path(str(SCENE_FILE))
    _assert_same_model(shipped, built.model, atol=1e-9)
    tissue = shipped.geom("tissue")
    np.testing.assert_allclose(tissue.size, [0.05, 0.05, 0.5e-3 * DEFAULT_THICKNESS_MM],
                               rtol=1e-12)


def test_written_scene_loads_elsewhere_with_its_meshes(tmp_path, monkeypatch) -> None:
    # An arm file with a mesh given relative to its folder: the written scene still finds it.
    arm_dir = tmp_path / "arm"
    arm_dir.mkdir()
    (arm_dir / "marker.obj").write_text(
        "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    text = ARM_FILE.read_text().replace(
        "  <worldbody>", '  <asset>\n    <mesh name="marker" file="marker.obj"/>\n  </asset>\n'
        "  <worldbody>", 1).replace(
        '<site name="flange" size="0.005" rgba="1 0 0 1"/>',
        '<site name="flange" size="0.005" rgba="1 0 0 1"/>'
        '<geom name="marker" type="mesh" mesh="marker" contype="0" conaffinity="0"/>', 1)
    (arm_dir / "my_arm.xml").write_text(text)
    scene = build_scene(TissueBlock(100.0, 30.0, 4.5506),
                        RobotConfig(arm_file=str(arm_dir / "my_arm.xml")), needle=CT1)
    out = tmp_path / "out" / "scene.xml"
    out.parent.mkdir()
    write_scene_xml(scene, out, header="test -- scene")
    assert [p.name for p in out.parent.iterdir()] == ["scene.xml"]  # no temporary file left
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    loaded = mujoco.MjModel.from_xml_path(str(out))
    assert loaded.nmesh == 1 and loaded.mesh_vertnum[0] == 4
    _assert_same_model(loaded, scene.model, atol=1e-12)


def test_build_scene_resizes_block_and_places_base() -> None:
    block = TissueBlock(width_mm=120.0, height_mm=30.0, thickness_mm=50.0)
    config = RobotConfig(base_offset_mm=(-500.0, -250.0, -400.0), base_yaw_deg=40.0)
    scene = build_scene(block, config)
    model = scene.model
    np.testing.assert_allclose(model.geom("tissue").size, [0.06, 0.015, 0.025])
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    # Tissue box spans [0, W] x [0, H] x [-T/2, T/2] in the tissue frame.
    corner_low = scene.frame.points3_to_world(np.array([[0.0, 0.0, -25.0]]))[0]
    corner_high = scene.frame.points3_to_world(np.array([[120.0, 30.0, 25.0]]))[0]
    centre = data.geom_xpos[model.geom("tissue").id]
    np.testing.assert_allclose(centre, 0.5 * (corner_low + corner_high), atol=1e-12)
    base = data.xpos[model.body("base").id]
    np.testing.assert_allclose(
        base, scene.frame.points3_to_world(np.array([[-500.0, -250.0, -400.0]]))[0], atol=1e-12
    )
    base_x = data.xmat[model.body("base").id].reshape(3, 3)[:, 0]
    yaw = math.radians(40.0)
    expected = scene.frame.world_R_tissue @ [math.sin(yaw), 0.0, math.cos(yaw)]
    np.testing.assert_allclose(base_x, expected, atol=1e-12)
    # The table edge stays 5 mm in front of the block's near face.
    table = model.geom("table").id
    near_edge_nt = model.geom_pos[table][2] - model.geom_size[table][2]
    assert near_edge_nt == pytest.approx(-0.025 - 0.005)


def test_counter_clockwise_needle_is_mirrored() -> None:
    scene = build_scene(direction=1, config=RobotConfig(grasp_from_swage_rad=0.5))
    model = scene.model
    grasp = model.site("needle_grasp").pos  # in the needle frame
    assert math.atan2(grasp[1], grasp[0]) == pytest.approx(-(math.pi - 0.5))
    needle = model.body("needle").id
    wires = [g for g in range(model.ngeom) if model.geom_bodyid[g] == needle]
    assert np.all(model.geom_pos[wires][:, 1] < 0.0)  # body on the -y side


def test_collision_pairs_exclude_needle_jaws_and_shaft_over_block() -> None:
    scene = build_scene(TissueBlock(thickness_mm=40.0))
    arm_names = {a for a, _ in scene.collision_geom_names}
    assert "link7_flange_housing" in arm_names and "driver_adapter" in arm_names
    assert not any(n.startswith(("needle_wire", "jaw_")) for n in arm_names)
    # Shaft segments 5 (10-35 mm from the needle plane) run over the 40 mm block.
    assert "driver_shaft_5" not in arm_names and "driver_shaft_4" in arm_names
    # 100 mm block: segment 4 (35-60 mm) is over it, segment 3 (60-85 mm) is not.
    thick = {a for a, _ in build_scene(TissueBlock(thickness_mm=100.0)).collision_geom_names}
    assert "driver_shaft_4" not in thick and "driver_shaft_3" in thick


def test_other_arm_file_is_included(tmp_path) -> None:
    copy = tmp_path / "my_arm.xml"
    copy.write_text(ARM_FILE.read_text().replace('model="stitchsim_panda"', 'model="my_arm"'))
    scene = build_scene(config=RobotConfig(arm_file=str(copy)))
    default = build_scene()
    assert scene.joint_names == default.joint_names
    np.testing.assert_array_equal(scene.joint_range_rad, default.joint_range_rad)
    with pytest.raises(InputError, match="arm_file"):
        build_scene(config=RobotConfig(arm_file=str(tmp_path / "missing.xml")))
