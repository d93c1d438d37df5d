"""Build the compiled MuJoCo scene for one scenario: block size, arm placement, needle.

``models/scene_template.xml`` (which includes ``models/panda.xml``) is edited with
``mujoco.MjSpec`` before compiling:

* the tissue block is resized to W x H x thickness and the clamp, the table edge (5 mm in
  front of the block's near face) and the cameras follow it;
* the arm's ``base`` body is placed at ``RobotConfig.base_offset_mm`` / ``base_yaw_deg``
  relative to the tissue frame, on a pedestal that reaches the floor;
* the needle is built from the scenario's ``[needle]`` and attached to the jaws
  (stitchsim.robot.needle_model: ``NeedleGeometry``, ``_build_needle``);
* for a plan with a grasp (counter-traction), a second arm of the same kind (the same arm
  file, every name prefixed ``grasper_``) is placed at ``RobotConfig.grasper`` and its needle
  driver is replaced by a forceps whose jaws hold the top surface strip of the grasp's width
  (stitchsim.robot.forceps: ``Forceps``, ``_place_grasper``, ``_build_forceps``; the site
  ``grasp_centre`` is the jaws' centre, with the tissue's axes).
  One arm is built when the plan has no grasp: exactly today's scene.

``models/scene.xml`` is what this module builds for the default scenario
(``scenarios/block_10x10.toml``), written by ``python -m stitchsim.robot.scene --write
models/scene.xml``; ``write_scene_xml`` writes any built scene (``stitchsim feasibility
--scene-out``) as one self-contained MJCF file at full float precision.

Why the arm stands beside the table: the driver shaft is parallel to the needle axis n_t and
passes through the grasp point, a few millimetres above the tissue surface, so the flange
and the wrist are at the height of the tissue surface. On the table top they would hit it;
beyond the table edge (the block sits at the edge) they are clear.

Collision pairs for the IK and the feasibility check: every arm geom (links, adapter, the
proximal shaft) against the environment (table and legs, tissue, clamp). Left out, because
they touch or overhang the tissue by design: the needle, the jaws and the shaft segments
that run over the block (those nearer than thickness/2 + 5 mm to the needle plane).

With the second arm: its geoms (links, adapter, the forceps shaft but the last
FORCEPS_TIP_CLEARANCE_MM before the jaws) against the environment, except its base body
(mounted on the table top by default, touching it by design), and every geom of one arm
that is checked against the environment against every one of the other arm (base
included). Contact bits: the second arm's geoms get contype=4, conaffinity=3, so that they
pass MuJoCo's (and mink's) contype/conaffinity test against the environment (contype 1)
and the needle arm (contype 2) but not against themselves.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import xml.etree.ElementTree as ElementTree
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.errors import InputError
from stitchsim.package_data import MODELS_DIR, SCENARIOS_DIR
from stitchsim.robot.config import RobotConfig
from stitchsim.robot.forceps import (
    FORCEPS_TIP_CLEARANCE_MM,
    GRASPER_PREFIX,
    Forceps,
    _build_forceps,
    _merge_home_keys,
    _place_grasper,
)
from stitchsim.robot.frames import MM_TO_M, TissueFrame
from stitchsim.robot.needle_model import (
    CLOCKWISE,
    COUNTER_CLOCKWISE,
    NeedleGeometry,
    _build_needle,
)
from stitchsim.robot.scene_common import (
    ARM_FILE,
    PEDESTAL_HALF_WIDTH_M,
    TABLE_DEPTH_MM,
    TABLE_EDGE_GAP_MM,
    TABLE_MARGIN_X_MM,
    TissueBlock,
    _set_quat,
    base_rotation_in_tissue,
)

SCENE_TEMPLATE_FILE = MODELS_DIR / "scene_template.xml"
"""The hand-written scene (table, block, clamp, lights, cameras) that includes the arm."""
SCENE_FILE = MODELS_DIR / "scene.xml"
"""The scene as built for DEFAULT_SCENARIO_FILE (generated; see the module docstring)."""
DEFAULT_SCENARIO_FILE = SCENARIOS_DIR / "block_10x10.toml"
ARM_INCLUDE = '<include file="panda.xml"/>'

SHAFT_CLEARANCE_MM = 5.0
"""Shaft segments nearer than thickness/2 + this to the needle plane are not collision-checked."""

CLAMP_WIDTH_MM = 15.0
CLAMP_OVERHANG_MM = 5.0
TABLE_TOP_THICKNESS_MM = 40.0
TABLE_LEG_INSET_MM = 50.0
CLOSEUP_DISTANCE_MM = 100.0
OVERVIEW_DISTANCE_M = 2.0

ARM_NAMES = ("needle", "grasper")
"""The arms of a scene, in the order of their joints and actuators."""

CLOSEUP_MARGIN = 1.12
"""aim_closeup leaves this factor of room around the box it frames."""

ENVIRONMENT_GEOMS = (
    "table",
    "table_leg_0",
    "table_leg_1",
    "table_leg_2",
    "table_leg_3",
    "tissue",
    "clamp",
)


@dataclass(frozen=True)
class RobotScene:
    """A compiled scene and what the robot modules need to know about it.

    Attributes:
        model: the compiled model (one per scenario; make MjData from it as needed).
        frame: tissue frame (world_T_tissue) and block size.
        block: the block size used.
        config: the RobotConfig used.
        direction: -1 clockwise stitch (theta decreasing), +1 counter-clockwise.
        joint_names: names of the actuated joints, in actuator order.
        qpos_indices: (n,) qpos address of each actuated joint.
        dof_indices: (n,) dof address of each actuated joint.
        joint_range_rad: (n, 2) joint ranges, rad (m for a prismatic joint).
        velocity_limit_rad_s: (n,) joint speed limits (numeric "joint_velocity_limit"),
            rad/s (m/s for a prismatic joint).
        torque_limit_nm: (n,) actuator force limits (forcerange upper bound), N m (N for a
            prismatic joint).
        home_q: (nq,) the model's whole qpos at keyframe "home".
        collision_pairs: (m, 2) geom ids (arm geom, environment geom) to keep apart.
        needle_centre_site: site id; also needle_tip_site, needle_grasp_site, flange_site.
        needle_body: body id of the needle (for xfrc_applied).
        needle_radius_m: needle radius R (|needle_tip - needle_centre|), m.
        needle: the needle the scene was built with.
        spec: the edited MjSpec that ``model`` was compiled from (for ``write_scene_xml``).
        arm_columns: arm name -> (k,) columns of that arm's joints in ``joint_names``
            ({"needle": 0..6} for one arm; "grasper" too with the second arm).
        collision_pair_arm: (m,) the arm (index into ARM_NAMES) of each collision pair.
        arm_pairs: (p, 2) geom ids (needle-arm geom, grasper geom) to keep apart; (0, 2)
            for one arm.
        grasper: the second arm's forceps, or None for one arm.
    """

    model: mujoco.MjModel
    frame: TissueFrame
    block: TissueBlock
    config: RobotConfig
    direction: int
    joint_names: tuple[str, ...]
    qpos_indices: NDArray[np.int64]
    dof_indices: NDArray[np.int64]
    joint_range_rad: NDArray[np.float64]
    velocity_limit_rad_s: NDArray[np.float64]
    torque_limit_nm: NDArray[np.float64]
    home_q: NDArray[np.float64]
    collision_pairs: NDArray[np.int64]
    needle_centre_site: int
    needle_tip_site: int
    needle_grasp_site: int
    flange_site: int
    needle_body: int
    needle_radius_m: float
    needle: NeedleGeometry
    spec: mujoco.MjSpec
    arm_columns: dict[str, NDArray[np.int64]] = dataclasses.field(default_factory=dict)
    collision_pair_arm: NDArray[np.int64] = dataclasses.field(
        default_factory=lambda: np.zeros(0, dtype=np.int64))
    arm_pairs: NDArray[np.int64] = dataclasses.field(
        default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    grasper: Forceps | None = None

    @property
    def collision_geom_names(self) -> list[tuple[str, str]]:
        """Names of the collision pairs (arm geom, environment geom)."""
        return [
            (self.model.geom(int(a)).name, self.model.geom(int(b)).name)
            for a, b in self.collision_pairs
        ]

    @property
    def arm_pair_names(self) -> list[tuple[str, str]]:
        """Names of the arm-to-arm pairs (needle-arm geom, grasper geom)."""
        return [
            (self.model.geom(int(a)).name, self.model.geom(int(b)).name)
            for a, b in self.arm_pairs
        ]

    @property
    def arms(self) -> tuple[str, ...]:
        """The scene's arms: ("needle",) or ("needle", "grasper")."""
        return tuple(name for name in ARM_NAMES if name in self.arm_columns)


def load_scene_spec(arm_file: str | None = None) -> mujoco.MjSpec:
    """Parse models/scene_template.xml, including ``arm_file`` instead of panda.xml if given.

    Args:
        arm_file: an MJCF arm file keeping panda.xml's contract (None: panda.xml).

    Returns:
        The uncompiled spec.

    Raises:
        InputError: the arm file does not exist, is no MJCF, or has no body ``base``.
    """
    if arm_file is None:
        return mujoco.MjSpec.from_file(str(SCENE_TEMPLATE_FILE))
    arm_path = Path(arm_file).resolve()
    if not arm_path.is_file():
        raise InputError(f"robot.arm_file: no such file: {arm_path}")
    text = SCENE_TEMPLATE_FILE.read_text()
    if ARM_INCLUDE not in text:
        raise RuntimeError(f"{SCENE_TEMPLATE_FILE} no longer contains {ARM_INCLUDE}")
    text = text.replace(ARM_INCLUDE, f'<include file="{arm_path}"/>')
    try:
        spec = mujoco.MjSpec.from_string(text)
    except ValueError as exc:
        raise InputError(f"robot.arm_file: {arm_path}: not an MJCF arm ("
                         f"{' '.join(str(exc).split())})") from None
    if spec.body("base") is None:
        raise InputError(f"robot.arm_file: {arm_path}: no body 'base' (an arm file keeps the "
                         f"contract at the top of {ARM_FILE.name})")
    return spec


def _resize_environment(spec: mujoco.MjSpec, block: TissueBlock) -> None:
    """Resize tissue, clamp and table (all in the bench body = tissue frame, metres)."""
    width = block.width_mm * MM_TO_M
    height = block.height_mm * MM_TO_M
    half_depth = 0.5 * block.thickness_mm * MM_TO_M
    tissue = spec.geom("tissue")
    tissue.pos = [width / 2, height / 2, 0.0]
    tissue.size = [width / 2, height / 2, half_depth]

    clamp_half_width = 0.5 * CLAMP_WIDTH_MM * MM_TO_M
    overhang = CLAMP_OVERHANG_MM * MM_TO_M
    clamp = spec.geom("clamp")
    clamp.pos = [width + clamp_half_width, (height + overhang) / 2, 0.0]
    clamp.size = [clamp_half_width, (height + overhang) / 2, half_depth + overhang]

    edge = -(half_depth + TABLE_EDGE_GAP_MM * MM_TO_M)
    half_top = 0.5 * TABLE_TOP_THICKNESS_MM * MM_TO_M
    half_table_x = 0.5 * width + TABLE_MARGIN_X_MM * MM_TO_M
    half_table_n = 0.5 * TABLE_DEPTH_MM * MM_TO_M
    table = spec.geom("table")
    table.pos = [width / 2, -half_top, edge + half_table_n]
    table.size = [half_table_x, half_top, half_table_n]
    inset = TABLE_LEG_INSET_MM * MM_TO_M
    leg_x = (width / 2 - half_table_x + inset, width / 2 + half_table_x - inset)
    leg_n = (edge + inset, edge + 2 * half_table_n - inset)
    for index, (x_t, n_t) in enumerate([(x, n) for n in leg_n for x in leg_x]):
        leg = spec.geom(f"table_leg_{index}")
        leg.pos = [x_t, leg.pos[1], n_t]


def _place_base(spec: mujoco.MjSpec, frame: TissueFrame, config: RobotConfig) -> np.ndarray:
    """Put the arm base at the configured pose; size the pedestal under it. Returns base pos."""
    position, quat = frame.body_pose_to_world(
        config.base_offset_mm, base_rotation_in_tissue(config.base_yaw_deg)
    )
    if position[2] < 0.0:
        raise InputError(
            f"robot.base_offset_mm: the base would be {-position[2]:.3f} m below the floor"
        )
    base = spec.body("base")
    base.pos = position
    _set_quat(base, quat)
    pedestal = spec.geom("pedestal")
    half_height = max(0.5 * position[2], 1e-3)
    pedestal.pos = [position[0], position[1], half_height]
    pedestal.size = [PEDESTAL_HALF_WIDTH_M, PEDESTAL_HALF_WIDTH_M, half_height]
    pedestal.quat = quat
    return position


def _look_at_quat(
    eye: NDArray[np.float64], target: NDArray[np.float64], up: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Camera quaternion (w, x, y, z) looking from eye to target (camera looks along -z)."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    rotation = np.column_stack([right, cam_up, -forward])
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    return quat


def _aim_cameras(
    spec: mujoco.MjSpec,
    frame: TissueFrame,
    block: TissueBlock,
    bite_point_mm: tuple[float, float],
    base_position: NDArray[np.float64],
    grasper_base: NDArray[np.float64] | None = None,
) -> None:
    """Close-up along -n_t at the bite; overview of the arm(s) and the table.

    One arm: from the clamp side, beyond the table, above (tissue direction (0.55, 0.55,
    0.63)). Two arms (one on each side of the table): from the clamp side (+x_t) and above,
    between the arms (tissue direction (0.8, 0.55, 0.25)), so that neither arm is between
    the camera and the bite."""
    closeup = spec.camera("closeup")
    closeup.pos = [
        bite_point_mm[0] * MM_TO_M,
        bite_point_mm[1] * MM_TO_M,
        (0.5 * block.thickness_mm + CLOSEUP_DISTANCE_MM) * MM_TO_M,
    ]
    _set_quat(closeup, np.array([1.0, 0.0, 0.0, 0.0]))
    bite_world = frame.points_to_world(np.array([bite_point_mm]))[0]
    if grasper_base is None:
        target = 0.5 * (bite_world + base_position) + np.array([0.0, 0.0, 0.1])
        # From the clamp side, beyond the table, above: sees the arm across the table.
        view_direction = frame.offsets_to_world(np.array([[0.55, 0.55, 0.63]]))[0]
    else:
        target = (0.5 * bite_world + 0.25 * (base_position + grasper_base)
                  + np.array([0.0, 0.0, 0.1]))
        view_direction = frame.offsets_to_world(np.array([[0.8, 0.55, 0.25]]))[0]
    view_direction /= np.linalg.norm(view_direction)
    eye = target + OVERVIEW_DISTANCE_M * view_direction
    overview = spec.camera("overview")
    overview.pos = eye
    _set_quat(overview, _look_at_quat(eye, target, np.array([0.0, 0.0, 1.0])))


def aim_closeup(model: mujoco.MjModel, block: TissueBlock, low_mm: NDArray[np.float64],
                high_mm: NDArray[np.float64], aspect: float) -> None:
    """Move the compiled model's ``closeup`` camera (it looks along -n_t, image x = x_t,
    image y = y_t) so that the tissue-plane box [low_mm, high_mm] (mm) fills its view with
    CLOSEUP_MARGIN to spare, for an image of width / height ``aspect``.

    The camera is on the bench body, whose frame is the tissue frame (metres): it goes to
    (centre_x, centre_y, D) with D = max(h, w / aspect) / tan(fovy / 2), h and w the box's
    half height and half width times the margin; never nearer than the block's face plus
    5 mm.

    Args:
        model: the compiled model; its ``cam_pos`` of ``closeup`` is changed in place.
        block: the tissue block (its thickness bounds the distance).
        low_mm: (2,) float, the box's lower corner, tissue plane, mm.
        high_mm: (2,) float, the box's upper corner, tissue plane, mm.
        aspect: the image's width / height.
    """
    camera = model.camera("closeup").id
    low, high = np.asarray(low_mm, dtype=float), np.asarray(high_mm, dtype=float)
    centre = 0.5 * (low + high)
    half = 0.5 * (high - low) * CLOSEUP_MARGIN
    tan_half = math.tan(math.radians(float(model.cam_fovy[camera])) / 2.0)
    distance = max(half[1], half[0] / aspect) / tan_half
    distance = max(distance, 0.5 * block.thickness_mm + 5.0)
    model.cam_pos[camera] = np.array([centre[0], centre[1], distance]) * MM_TO_M


def _actuated_joints(model: mujoco.MjModel) -> NDArray[np.int64]:
    joint_ids = []
    for actuator in range(model.nu):
        if model.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_JOINT:
            raise InputError(f"actuator {model.actuator(actuator).name} does not drive a joint")
        joint_ids.append(int(model.actuator_trnid[actuator, 0]))
    return np.array(joint_ids, dtype=np.int64)


def _subtree_bodies(model: mujoco.MjModel, root: int) -> set[int]:
    bodies = {root}
    for body in range(root + 1, model.nbody):
        if int(model.body_parentid[body]) in bodies:
            bodies.add(body)
    return bodies


def _colliding_geoms(model: mujoco.MjModel, data: mujoco.MjData, bodies: set[int],
                     shaft_prefix: str, shaft_kept: Callable[[np.ndarray], bool]) -> list[int]:
    """The collision geoms of ``bodies``; a shaft segment (name ``shaft_prefix*``, a
    capsule) only where ``shaft_kept(its two end points (2, 3) m)``: the segments that run
    over the tissue touch it by design."""
    geoms = []
    for geom in range(model.ngeom):
        if int(model.geom_bodyid[geom]) not in bodies:
            continue
        if model.geom_contype[geom] == 0 and model.geom_conaffinity[geom] == 0:
            continue
        if model.geom(geom).name.startswith(shaft_prefix):
            half_length = model.geom_size[geom, 1]
            geom_axis = data.geom_xmat[geom].reshape(3, 3)[:, 2]
            ends = data.geom_xpos[geom] + np.outer([-half_length, half_length], geom_axis)
            if not shaft_kept(ends):
                continue
        geoms.append(geom)
    return geoms


def _collision_pairs(
    model: mujoco.MjModel, block: TissueBlock, needle_centre_site: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """(arm geom, environment geom) pairs, the arm (index into ARM_NAMES) of each, and the
    (needle-arm geom, grasper geom) pairs, as geom ids (see the module docstring)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    arm_bodies = _subtree_bodies(model, model.body("base").id)
    excluded_bodies = _subtree_bodies(model, model.body("jaws").id)
    centre = data.site_xpos[needle_centre_site]
    axis = data.site_xmat[needle_centre_site].reshape(3, 3)[:, 2]
    min_shaft_distance = (0.5 * block.thickness_mm + SHAFT_CLEARANCE_MM) * MM_TO_M
    arm_geoms = _colliding_geoms(
        model, data, arm_bodies - excluded_bodies, "driver_shaft_",
        lambda ends: np.min(np.abs((ends - centre) @ axis)) >= min_shaft_distance)
    environment = [model.geom(name).id for name in ENVIRONMENT_GEOMS]
    pairs = [(a, e) for a in arm_geoms for e in environment]
    owner = [0] * len(pairs)
    arm_pairs: list[tuple[int, int]] = []
    grasper_base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, GRASPER_PREFIX + "base")
    if grasper_base >= 0:
        grasper_bodies = _subtree_bodies(model, grasper_base)
        site = model.site("grasp_centre").id
        tip = data.site_xpos[site]
        clearance = FORCEPS_TIP_CLEARANCE_MM * MM_TO_M
        grasper_geoms = _colliding_geoms(
            model, data, grasper_bodies, "forceps_shaft_",
            lambda ends: np.min(np.linalg.norm(ends - tip, axis=1)) >= clearance)
        for geom in grasper_geoms:
            if int(model.geom_bodyid[geom]) != grasper_base:  # mounted: touches by design
                pairs += [(geom, e) for e in environment]
                owner += [1] * len(environment)
        arm_pairs = [(a, g) for a in arm_geoms for g in grasper_geoms]
    return (np.array(pairs, dtype=np.int64).reshape(-1, 2), np.array(owner, dtype=np.int64),
            np.array(arm_pairs, dtype=np.int64).reshape(-1, 2))


def _absolute_asset_paths(spec: mujoco.MjSpec, base_dir: Path) -> None:
    """Make the file of every mesh, height field, skin and texture an absolute path.

    A relative file is taken relative to ``base_dir`` (the folder of the arm file, which
    holds the scene's only file assets) and meshdir or texturedir, so that the compiled
    scene does not depend on the working folder and a scene written elsewhere by
    write_scene_xml still loads them.
    """
    groups = (
        (spec.meshes, spec.meshdir),
        (spec.hfields, spec.meshdir),
        (spec.skins, spec.meshdir),
        (spec.textures, spec.texturedir),
    )
    for elements, folder in groups:
        for element in elements:
            if element.file and not Path(element.file).is_absolute():
                element.file = str((base_dir / folder / element.file).resolve())


def build_scene(
    block: TissueBlock | None = None,
    config: RobotConfig | None = None,
    direction: int = CLOCKWISE,
    bite_point_mm: tuple[float, float] | None = None,
    edit_spec: Callable[[mujoco.MjSpec], None] | None = None,
    needle: NeedleGeometry | None = None,
    grasp_width_mm: float | None = None,
) -> RobotScene:
    """Compile the scene for a block size, a robot configuration and a stitch direction.

    Args:
        block: tissue block size (default 100 x 100 x 40 mm).
        config: robot placement and grasp (default RobotConfig()).
        direction: -1 for a clockwise stitch (theta decreasing), +1 counter-clockwise.
        bite_point_mm: tissue-plane point the close-up camera looks at (default (W/4, H)).
        edit_spec: called with the edited spec just before it is compiled, to add elements
            that do not change the arm or the environment (e.g. the renderer's tissue mesh).
        needle: the needle the driver holds (default NeedleGeometry(): the SH 1/2 circle).
        grasp_width_mm: jaw width (mm) of the forceps on a second arm placed at
            ``config.grasper``; None (default): one arm, no forceps.

    ``config.kind == "psm"``: the dVRK PSM(s) through their ports instead of the Panda(s)
    (stitchsim.robot.psm_scene), with the same RobotScene contract.

    Returns:
        The compiled ``RobotScene``.

    Raises:
        InputError: a bad arm file, an arm base below the floor, a grasper base inside the
            table, a grasp width not > 0, or joint speed limits that do not match the
            actuated joints.
        ValueError: ``direction`` is not -1 or +1.
    """
    block = block or TissueBlock()
    config = config or RobotConfig()
    needle = needle or NeedleGeometry()
    if direction not in (CLOCKWISE, COUNTER_CLOCKWISE):
        raise ValueError(f"direction must be -1 or +1, got {direction}")
    if config.kind == "psm":
        from stitchsim.robot.psm_scene import build_psm_scene

        bite = bite_point_mm or (0.25 * block.width_mm, block.height_mm)
        return build_psm_scene(block, config, direction, bite, edit_spec, needle,
                               grasp_width_mm)
    spec = load_scene_spec(config.arm_file)
    bench = spec.body("bench")
    frame = TissueFrame.from_pose(
        bench.pos, bench.quat, block.width_mm, block.height_mm, block.thickness_mm
    )
    _resize_environment(spec, block)
    base_position = _place_base(spec, frame, config)
    _build_needle(spec, needle, config.grasp_from_swage_rad, direction)
    grasper_base = None
    if grasp_width_mm is not None:
        if not (math.isfinite(grasp_width_mm) and grasp_width_mm > 0.0):
            raise InputError(f"grasp: width_mm must be > 0, got {grasp_width_mm!r}")
        home = spec.key("home")
        needle_q, needle_ctrl = list(home.qpos), list(home.ctrl)
        grasper_base = _place_grasper(spec, frame, block, config.grasper, config.arm_file)
        _build_forceps(spec, block, grasp_width_mm)
        _merge_home_keys(spec, needle_q, needle_ctrl)
    bite = bite_point_mm or (0.25 * block.width_mm, block.height_mm)
    _aim_cameras(spec, frame, block, bite, base_position, grasper_base)
    if edit_spec is not None:
        edit_spec(spec)
    arm_dir = Path(config.arm_file).resolve().parent if config.arm_file else MODELS_DIR
    _absolute_asset_paths(spec, arm_dir)
    model = spec.compile()

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    frame = TissueFrame.from_model(model, data, block.width_mm, block.height_mm, block.thickness_mm)
    joint_ids = _actuated_joints(model)
    velocity_limits = np.asarray(model.numeric("joint_velocity_limit").data, dtype=float)
    if grasp_width_mm is not None:
        velocity_limits = np.concatenate([velocity_limits, np.asarray(
            model.numeric(GRASPER_PREFIX + "joint_velocity_limit").data, dtype=float)])
    if velocity_limits.shape != joint_ids.shape:
        raise InputError(
            f"numeric joint_velocity_limit has {velocity_limits.size} values for "
            f"{joint_ids.size} actuated joints"
        )
    needle_centre_site = model.site("needle_centre").id
    pairs, pair_arm, arm_pairs = _collision_pairs(model, block, needle_centre_site)
    joint_names = tuple(model.joint(int(j)).name for j in joint_ids)
    grasper_columns = np.array([k for k, name in enumerate(joint_names)
                                if name.startswith(GRASPER_PREFIX)], dtype=np.int64)
    arm_columns = {"needle": np.array([k for k, name in enumerate(joint_names)
                                       if not name.startswith(GRASPER_PREFIX)], dtype=np.int64)}
    forceps = None
    if grasp_width_mm is not None:
        arm_columns["grasper"] = grasper_columns
        forceps = Forceps(
            grasp_centre_site=model.site("grasp_centre").id,
            jaw_tip_sites=(model.site("grasp_jaw_tip_near").id,
                           model.site("grasp_jaw_tip_far").id),
            body=model.body("forceps").id,
            width_mm=float(grasp_width_mm),
            opening_mm=float(block.thickness_mm),
        )
    return RobotScene(
        model=model,
        frame=frame,
        block=block,
        config=config,
        direction=direction,
        joint_names=joint_names,
        qpos_indices=model.jnt_qposadr[joint_ids].astype(np.int64),
        dof_indices=model.jnt_dofadr[joint_ids].astype(np.int64),
        joint_range_rad=model.jnt_range[joint_ids].copy(),
        velocity_limit_rad_s=velocity_limits,
        torque_limit_nm=model.actuator_forcerange[:, 1].copy(),
        home_q=model.key("home").qpos.copy(),
        collision_pairs=pairs,
        needle_centre_site=needle_centre_site,
        needle_tip_site=model.site("needle_tip").id,
        needle_grasp_site=model.site("needle_grasp").id,
        flange_site=model.site("flange").id,
        needle_body=model.body("needle").id,
        needle_radius_m=float(
            np.linalg.norm(
                data.site_xpos[model.site("needle_tip").id] - data.site_xpos[needle_centre_site]
            )
        ),
        needle=needle,
        spec=spec,
        arm_columns=arm_columns,
        collision_pair_arm=pair_arm,
        arm_pairs=arm_pairs,
        grasper=forceps,
    )


def build_scenario_scene(
    scenario: Any,
    config: RobotConfig | None = None,
    direction: int | None = None,
    bite_point_mm: tuple[float, float] | None = None,
    edit_spec: Callable[[mujoco.MjSpec], None] | None = None,
    grasp_width_mm: float | None = None,
) -> RobotScene:
    """build_scene for a Scenario: its block, its [robot] (or ``config``), its needle.

    Args:
        scenario: a stitchsim.scenario.Scenario.
        config: robot placement overriding ``scenario.robot`` (None: scenario.robot, else
            the default RobotConfig()).
        direction: stitch direction (None: the scenario's bite direction).
        bite_point_mm: close-up camera aim (None: the bite centre on the top surface,
            (bite.centre_x_mm, H), as the feasibility check uses).
        edit_spec: see build_scene.
        grasp_width_mm: see build_scene (the plan's ``path.grasp.width_mm``; None: one arm).

    Returns:
        The compiled ``RobotScene``.

    Raises:
        InputError: as build_scene.
    """
    tissue = scenario.tissue
    return build_scene(
        TissueBlock.of(tissue),
        config or scenario.robot or RobotConfig(),
        direction=scenario.bite.turn_sign if direction is None else direction,
        bite_point_mm=bite_point_mm or (scenario.bite.centre_x_mm, tissue.height_mm),
        edit_spec=edit_spec,
        needle=NeedleGeometry.of(scenario.needle),
        grasp_width_mm=grasp_width_mm,
    )


def check_scenario_scene(scenario: Any, config: RobotConfig | None = None,
                         with_grasper: bool = False) -> None:
    """Build (and drop) the scenario's robot scene, so that a bad placement (an arm base
    below the floor, a grasper base inside the table) or an arm file that is no MJCF arm is
    an InputError before any simulation, not after it.

    Args:
        scenario: a stitchsim.scenario.Scenario.
        config: the robot (None: the scenario's ``[robot]``, else ``RobotConfig()``).
        with_grasper: the second arm too (a plan with a grasp), with the scenario's grasp
            width, else the default jaws (DEFAULT_JAW_WIDTH_MM).

    Raises:
        InputError: as build_scene.
    """
    from stitchsim.scenario import DEFAULT_JAW_WIDTH_MM

    width = None
    if with_grasper:
        width = scenario.grasp.width_mm if scenario.grasp is not None else DEFAULT_JAW_WIDTH_MM
    build_scenario_scene(scenario, config, grasp_width_mm=width)


# (tag, attribute) -> compiled-model array (by the element's id) that holds its value.
_PRECISE_VALUES: dict[str, tuple[mujoco.mjtObj, tuple[tuple[str, str], ...]]] = {
    "body": (mujoco.mjtObj.mjOBJ_BODY, (("pos", "body_pos"), ("quat", "body_quat"))),
    "geom": (
        mujoco.mjtObj.mjOBJ_GEOM,
        (("pos", "geom_pos"), ("quat", "geom_quat"), ("size", "geom_size")),
    ),
    "site": (
        mujoco.mjtObj.mjOBJ_SITE,
        (("pos", "site_pos"), ("quat", "site_quat"), ("size", "site_size")),
    ),
    "camera": (mujoco.mjtObj.mjOBJ_CAMERA, (("pos", "cam_pos"), ("quat", "cam_quat"))),
    "joint": (mujoco.mjtObj.mjOBJ_JOINT, (("range", "jnt_range"),)),
    "light": (mujoco.mjtObj.mjOBJ_LIGHT, (("pos", "light_pos"), ("dir", "light_dir"))),
}
_PRECISE_INERTIAL = (
    ("pos", "body_ipos"),
    ("quat", "body_iquat"),
    ("mass", "body_mass"),
    ("diaginertia", "body_inertia"),
)


def _restore_precision(xml: str, model: mujoco.MjModel) -> str:
    """MjSpec.to_xml() prints 6 significant digits; put back the compiled model's doubles.

    For every named body, geom, site, camera and light (and each body's inertial), each
    position / orientation / size attribute that the writer printed is replaced by the
    model's value (shortest repr that round-trips), if it agrees with the printed one to
    the printed precision (so a value the writer derived differently is left alone).
    """
    root = ElementTree.fromstring(xml)

    def restore(element: ElementTree.Element, pairs, index: int) -> None:
        for attribute, field in pairs:
            text = element.get(attribute)
            if text is None:
                continue
            printed = np.array(text.split(), dtype=float)
            exact = np.atleast_1d(getattr(model, field)[index])[: printed.size]
            if exact.size == printed.size and np.allclose(
                printed, exact, rtol=1e-5, atol=1e-12
            ):
                element.set(attribute, " ".join(repr(float(v)) for v in exact))

    for tag, (kind, pairs) in _PRECISE_VALUES.items():
        for element in root.iter(tag):
            name = element.get("name")
            if not name:
                continue
            index = mujoco.mj_name2id(model, kind, name)
            if index < 0:
                continue
            restore(element, pairs, index)
            if tag == "body":
                for inertial in element.findall("inertial"):
                    restore(inertial, _PRECISE_INERTIAL, index)
    ElementTree.indent(root, space="  ")
    return ElementTree.tostring(root, encoding="unicode") + "\n"


def scene_xml(scene: RobotScene, header: str | None = None) -> str:
    """The scene as one self-contained MJCF document (the arm included, full precision).

    Loading the text with ``mujoco.MjModel.from_xml_string`` / ``from_xml_path`` gives the
    scene's model: the same bodies, sites and geoms at the same places (to round-off).

    Args:
        scene: the compiled scene (its ``spec`` and ``model``).
        header: if given, goes first, as an XML comment (a double hyphen is written
            ``- -``).

    Returns:
        The MJCF text.
    """
    text = _restore_precision(scene.spec.to_xml(), scene.model)
    if header:
        comment = "\n".join(f"  {line}".rstrip() for line in header.strip().splitlines())
        text = f"<!--\n{comment.replace('--', '- -')}\n-->\n{text}"
    return text


def write_scene_xml(scene: RobotScene, path: str | Path, header: str | None = None) -> Path:
    """Write scene_xml(scene, header) to ``path`` atomically (temporary file + rename).

    Args:
        scene: the compiled scene.
        path: the output file.
        header: the XML comment written first (None: none).

    Returns:
        ``path`` as a ``Path``.
    """
    from stitchsim.results import atomic_write_bytes

    path = Path(path)
    atomic_write_bytes(path, scene_xml(scene, header).encode())
    return path


def default_scene_header(scenario_file: str | Path) -> str:
    """The header comment of the shipped models/scene.xml (XML comments cannot hold a
    double hyphen, so the options are named without theirs).

    Args:
        scenario_file: the scenario the scene is built for (its file name is named).

    Returns:
        The header text, several lines.
    """
    return (
        f"stitchsim scene as built for {Path(scenario_file).name} (generated: do not edit).\n"
        "Regenerate it with python -m stitchsim.robot.scene, option write models/scene.xml,\n"
        "from models/scene_template.xml (table, block, clamp, cameras), models/panda.xml\n"
        "(the arm and needle driver) and the scenario (block size, [robot] placement,\n"
        "[needle], bite). tests/test_robot_model.py checks that it matches\n"
        "stitchsim.robot.scene.build_scenario_scene for that scenario. For another\n"
        "scenario, stitchsim feasibility with option scene-out writes the scene it checks."
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m stitchsim.robot.scene --write FILE.xml [--scenario S.toml]``.

    Args:
        argv: the arguments (None: ``sys.argv[1:]``).

    Returns:
        The exit status: 0, or 2 for an InputError (printed on stderr).
    """
    from stitchsim.scenario import load_scenario

    parser = argparse.ArgumentParser(
        prog="python -m stitchsim.robot.scene",
        description="write the MJCF scene that stitchsim builds for a scenario",
    )
    parser.add_argument("--write", metavar="FILE.xml", required=True, help="output file")
    parser.add_argument(
        "--scenario",
        default=str(DEFAULT_SCENARIO_FILE),
        help="scenario TOML (default the shipped scenarios/block_10x10.toml)",
    )
    args = parser.parse_args(argv)
    try:
        scene = build_scenario_scene(load_scenario(args.scenario))
        write_scene_xml(scene, args.write, default_scene_header(args.scenario))
    except InputError as exc:
        print(f"{parser.prog}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.write}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
