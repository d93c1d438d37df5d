"""The second arm (counter-traction) and its forceps in the robot scene.

For a plan with a grasp, a second arm of the same kind (the same arm file, every name
prefixed GRASPER_PREFIX ``grasper_``) is placed at ``RobotConfig.grasper``
(``_place_grasper``, on a pedestal from the floor or from the table top); its needle driver
is replaced by a forceps built in code (``_build_forceps``): an adapter, a straight shaft of
FORCEPS_LENGTH_M and two flat jaws that close along n_t on the block's near and far faces,
holding the top surface strip of the grasp's width between them. The site ``grasp_centre``
is the jaws' centre: on the top surface, in the tissue plane (mid-depth, halfway between
the jaws), with the tissue's axes (x = x_t along the surface, y = y_t up, z = n_t the
closing direction), so that the grasp's target orientation is world_R_tissue for the whole
stitch (the jaws do not rotate). The shaft leaves the jaws upward, tilted FORCEPS_TILT_DEG
from y_t toward -x_t (away from the needle, over the free-edge side). Sites
``grasp_jaw_tip_near`` / ``grasp_jaw_tip_far`` mark the jaw tips (-n_t / +n_t face).
``_merge_home_keys`` makes one keyframe ``home`` for both arms (the second at
GRASPER_HOME_Q).

Units: the constants say theirs in their names (mm, m, deg); the MjSpec is in metres. The
second arm's geoms are in GRASPER_GEOM_GROUP and get contype GRASPER_CONTYPE, conaffinity
GRASPER_CONAFFINITY (see stitchsim.robot.scene for the collision pairs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.errors import InputError
from stitchsim.robot.config import GrasperConfig
from stitchsim.robot.frames import MM_TO_M, TissueFrame
from stitchsim.robot.needle_model import (
    NEEDLE_CENTRE_SITE_SIZE_M,
    NEEDLE_DENSITY_KG_M3,
    NEEDLE_SITE_SIZE_M,
)
from stitchsim.robot.scene_common import (
    ARM_FILE,
    PEDESTAL_HALF_WIDTH_M,
    TissueBlock,
    _set_quat,
    _table_footprint_mm,
    base_rotation_in_tissue,
)

GRASPER_PREFIX = "grasper_"
"""Prefix of every element of the second arm (the forceps' arm) in the scene."""

GRASPER_HOME_Q = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785)
"""The second arm's start posture (rad): the Panda's "ready" posture, flange pointing down."""

FORCEPS_LENGTH_M = 0.2
"""Flange to the jaws' centre (grasp_centre) along the forceps shaft, m [EST]."""

FORCEPS_TILT_DEG = 30.0
"""The forceps shaft leaves the jaws tilted this far from y_t (up) toward -x_t, degrees."""

FORCEPS_SHAFT_RADIUS_MM = 2.5
FORCEPS_ADAPTER_RADIUS_MM = 25.0
FORCEPS_ADAPTER_LENGTH_MM = 20.0
FORCEPS_SHAFT_SEGMENTS = 6
FORCEPS_SHAFT_START_MM = 4.0
"""The shaft starts this far above the jaws' centre (on the hinge over the top surface)."""

JAW_HALF_THICKNESS_MM = 0.4
JAW_DEPTH_MM = 3.0
"""How far the jaws reach down the block's faces below the top surface, mm."""

JAW_TOP_MM = 1.0
"""Jaw tops (and the hinge's underside) this far above the top surface, mm."""

FORCEPS_TIP_CLEARANCE_MM = 25.0
"""Forceps shaft segments nearer than this to grasp_centre are not collision-checked."""

FORCEPS_RGBA = (0.7, 0.72, 0.76, 1.0)
JAW_RGBA = (0.35, 0.55, 0.85, 1.0)

GRASPER_GEOM_GROUP = 2
"""Geom group of the second arm and its forceps (a renderer can hide them per panel)."""

GRASPER_CONTYPE = 4
GRASPER_CONAFFINITY = 3


@dataclass(frozen=True)
class Forceps:
    """The second arm's forceps in a compiled scene.

    Attributes:
        grasp_centre_site: site id at the jaws' centre (tissue axes, see the module
            docstring).
        jaw_tip_sites: (near, far) jaw tip site ids.
        body: the forceps body id (for the grasp's reaction, xfrc_applied).
        width_mm: jaw width along x_t (the grasp's width), mm.
        opening_mm: distance between the jaws' inner faces (the block thickness), mm.
    """

    grasp_centre_site: int
    jaw_tip_sites: tuple[int, int]
    body: int
    width_mm: float
    opening_mm: float


def _place_grasper(
    spec: mujoco.MjSpec, frame: TissueFrame, block: TissueBlock, config: GrasperConfig,
    arm_file: str | None,
) -> NDArray[np.float64]:
    """Attach a second copy of the arm (names prefixed GRASPER_PREFIX) at ``config``, on a
    pedestal from the floor (beside the table) or from the table top (over the table), with
    its needle driver removed. Returns the base position (world, m)."""
    field_name = "robot.grasper.base_offset_mm"
    x_t, y_t, n_t = config.base_offset_mm
    (x_low, x_high), (n_low, n_high) = _table_footprint_mm(block)
    over_table = x_low < x_t < x_high and n_low < n_t < n_high
    if over_table and y_t < 0.0:
        raise InputError(f"{field_name}: the base ({x_t:g}, {y_t:g}, {n_t:g}) mm would be "
                         f"{-y_t:g} mm inside the table (over the table y_t must be >= 0)")
    position, quat = frame.body_pose_to_world(
        config.base_offset_mm, base_rotation_in_tissue(config.base_yaw_deg))
    if position[2] < 0.0:
        raise InputError(f"{field_name}: the base would be {-position[2]:.3f} m below the floor")
    arm_path = Path(arm_file).resolve() if arm_file else ARM_FILE
    try:
        arm_spec = mujoco.MjSpec.from_file(str(arm_path))
    except ValueError as exc:
        raise InputError(f"robot.arm_file: {arm_path}: not an MJCF arm ("
                         f"{' '.join(str(exc).split())})") from None
    base = spec.worldbody.add_frame().attach_body(arm_spec.body("base"), GRASPER_PREFIX, "")
    base.pos = position
    _set_quat(base, quat)
    driver = spec.body(GRASPER_PREFIX + "driver")
    if driver is None:
        raise InputError("the second arm has no body 'driver' to replace by the forceps")
    spec.delete(driver)
    for geom in base.find_all(mujoco.mjtObj.mjOBJ_GEOM):
        geom.group = GRASPER_GEOM_GROUP
        if geom.contype or geom.conaffinity:
            geom.contype = GRASPER_CONTYPE
            geom.conaffinity = GRASPER_CONAFFINITY
    floor_z = position[2] - frame.offsets_to_world([0.0, y_t, 0.0])[0][2] if over_table else 0.0
    half_height = 0.5 * (position[2] - floor_z)
    if half_height > 1e-4:
        pedestal = spec.worldbody.add_body(name=GRASPER_PREFIX + "pedestal")
        pedestal.add_geom(
            name=GRASPER_PREFIX + "pedestal", type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[position[0], position[1], floor_z + half_height],
            size=[PEDESTAL_HALF_WIDTH_M, PEDESTAL_HALF_WIDTH_M, half_height], quat=quat,
            contype=1, conaffinity=2, group=GRASPER_GEOM_GROUP, rgba=[0.2, 0.2, 0.22, 1.0])
    return position


def forceps_rotation_in_flange() -> NDArray[np.float64]:
    """(3, 3) flange_R_forceps: the forceps frame (= grasp_centre: x_t, y_t, n_t at the
    target) in the flange frame.

    In forceps axes the shaft runs from the jaws to the flange along
    d = (-sin b, cos b, 0), b = FORCEPS_TILT_DEG; the flange's z axis (toward the tool) is
    -d, its x axis n_t = (0, 0, 1), its y axis z x x = (-cos b, -sin b, 0). The columns of
    forceps_R_flange are those axes; flange_R_forceps is its transpose."""
    tilt = math.radians(FORCEPS_TILT_DEG)
    x_f = np.array([0.0, 0.0, 1.0])
    z_f = np.array([math.sin(tilt), -math.cos(tilt), 0.0])
    forceps_R_flange = np.column_stack([x_f, np.cross(z_f, x_f), z_f])
    return forceps_R_flange.T


def _build_forceps(spec: mujoco.MjSpec, block: TissueBlock, width_mm: float) -> None:
    """The forceps on the second arm's flange (see the module docstring), in metres.

    Body frame = the grasp_centre site frame: x = x_t, y = y_t, z = n_t at the target, so
    the body sits at (0, 0, FORCEPS_LENGTH_M) on the flange's z axis with
    flange_R_forceps. Jaws: boxes width_mm (x) by JAW_TOP_MM + JAW_DEPTH_MM (y) by
    2 JAW_HALF_THICKNESS_MM (z), inner faces on the block's faces n_t = -+thickness/2; a
    hinge box joins them over the top surface; the shaft (capsules) runs along d to the
    adapter at the flange. Jaws and hinge: contype = conaffinity = 0 (they hold the tissue
    by design; the tissue's reaction is an applied force)."""
    flange = spec.body(GRASPER_PREFIX + "flange")
    if flange is None:
        raise InputError("the second arm has no body 'flange' to carry the forceps")
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, forceps_rotation_in_flange().ravel())
    body = flange.add_body(name="forceps", pos=[0.0, 0.0, FORCEPS_LENGTH_M], quat=quat,
                           gravcomp=1.0)
    mm = MM_TO_M
    half_open = 0.5 * block.thickness_mm * mm
    jaw_half = [0.5 * width_mm * mm, 0.5 * (JAW_TOP_MM + JAW_DEPTH_MM) * mm,
                JAW_HALF_THICKNESS_MM * mm]
    jaw_y = 0.5 * (JAW_TOP_MM - JAW_DEPTH_MM) * mm
    jaw_z = half_open + JAW_HALF_THICKNESS_MM * mm
    for name, sign in (("near", -1.0), ("far", 1.0)):
        body.add_geom(name=f"grasp_jaw_{name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      pos=[0.0, jaw_y, sign * jaw_z], size=jaw_half, contype=0,
                      conaffinity=0, group=GRASPER_GEOM_GROUP, density=NEEDLE_DENSITY_KG_M3,
                      rgba=list(JAW_RGBA))
        body.add_site(name=f"grasp_jaw_tip_{name}", pos=[0.0, -JAW_DEPTH_MM * mm, sign * jaw_z],
                      size=[NEEDLE_SITE_SIZE_M, 0, 0], rgba=[1.0, 1.0, 0.0, 1.0])
    hinge_half_y = 0.5 * (FORCEPS_SHAFT_START_MM - JAW_TOP_MM) * mm
    body.add_geom(name="grasp_hinge", type=mujoco.mjtGeom.mjGEOM_BOX,
                  pos=[0.0, JAW_TOP_MM * mm + hinge_half_y, 0.0],
                  size=[jaw_half[0], hinge_half_y, jaw_z + jaw_half[2]], contype=0,
                  conaffinity=0, group=GRASPER_GEOM_GROUP, density=NEEDLE_DENSITY_KG_M3,
                      rgba=list(JAW_RGBA))
    body.add_site(name="grasp_centre", size=[NEEDLE_CENTRE_SITE_SIZE_M, 0, 0],
                  rgba=[0.0, 1.0, 1.0, 1.0])
    tilt = math.radians(FORCEPS_TILT_DEG)
    d = np.array([-math.sin(tilt), math.cos(tilt), 0.0])
    start = FORCEPS_SHAFT_START_MM * mm / math.cos(tilt)
    end = FORCEPS_LENGTH_M - FORCEPS_ADAPTER_LENGTH_MM * mm
    stations = np.linspace(start, end, FORCEPS_SHAFT_SEGMENTS + 1)
    for index, (a, b) in enumerate(zip(stations[:-1], stations[1:], strict=True)):
        body.add_geom(name=f"forceps_shaft_{index}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[*(a * d), *(b * d)], size=[FORCEPS_SHAFT_RADIUS_MM * mm, 0, 0],
                      contype=GRASPER_CONTYPE, conaffinity=GRASPER_CONAFFINITY,
                      group=GRASPER_GEOM_GROUP,
                      density=NEEDLE_DENSITY_KG_M3, rgba=list(FORCEPS_RGBA))
    body.add_geom(name="forceps_adapter", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  fromto=[*(end * d), *(FORCEPS_LENGTH_M * d)],
                  size=[FORCEPS_ADAPTER_RADIUS_MM * mm, 0, 0], contype=GRASPER_CONTYPE,
                  conaffinity=GRASPER_CONAFFINITY, group=GRASPER_GEOM_GROUP, density=2700.0,
                  rgba=[0.3, 0.3, 0.32, 1.0])


def _merge_home_keys(spec: mujoco.MjSpec, needle_q: list[float], needle_ctrl: list[float]
                     ) -> None:
    """One keyframe "home" for both arms: the needle arm's home (read before the second arm
    was attached: attaching clears the keyframes' values), then GRASPER_HOME_Q."""
    home = spec.key("home")
    other = spec.key(GRASPER_PREFIX + "home")
    home.qpos = list(needle_q) + list(GRASPER_HOME_Q)
    home.ctrl = needle_ctrl + list(GRASPER_HOME_Q)
    if other is not None:
        spec.delete(other)
