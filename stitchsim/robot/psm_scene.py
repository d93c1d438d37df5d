"""The compiled scene with the dVRK PSM(s) instead of the Panda(s).

The environment is models/scene_template.xml without the Panda (table, block, clamp,
cameras; the Panda's pedestal removed), resized as for the Panda (stitchsim.robot.scene).
The PSM (stitchsim.robot.psm) stands with its remote centre of motion at the port,
``RobotConfig.port_mm`` in tissue coordinates (x_t, y_t, n_t), mm, its base frame (DH
frame 0) turned so that the shaft points along the nominal direction d at
outer_yaw = outer_pitch = 0 (psm.rcm_rotation_in_tissue). d is ``shaft_direction``, or
by default the unit vector from the port to the bite point on the top surface (the needle
arm) or to the top surface R + 5 mm on the free-edge side of the bite (the forceps). A
translucent cannula ring marks each port (visual only).

One arm: joints ``outer_yaw`` ... ``jaw``. Two arms (a plan with a grasp): the needle arm's
names take the prefix ``psm1_``, the forceps arm's ``psm2_``. The IK sites keep their fixed
names (``needle_centre``, ``grasp_centre``), as in the Panda scene.

Collision pairs: every PSM geom that collides (the shaft capsules and the instrument
housing; not the wrist, the jaws or the needle) against the environment, and (two arms)
every needle-arm geom against every forceps-arm geom. The forceps arm's geoms are in
stitchsim.robot.forceps.GRASPER_GEOM_GROUP (the renderer hides them in a panel without the
grasp). The keyframe ``home`` has the shaft along d, the wrist straight, the jaws closed,
and outer_insertion such that the wrist pitch axis is at the distance from the port to the
shaft's aim point minus HOME_STANDOFF_MM.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np
from numpy.typing import NDArray

from stitchsim.errors import InputError
from stitchsim.robot import psm
from stitchsim.robot.config import RobotConfig
from stitchsim.robot.forceps import GRASPER_GEOM_GROUP, Forceps
from stitchsim.robot.frames import MM_TO_M, TissueFrame
from stitchsim.robot.needle_model import _build_needle

NEEDLE_PREFIX_TWO_ARMS = "psm1_"
GRASPER_PREFIX = "psm2_"

HOME_STANDOFF_MM = 20.0
"""At home the wrist pitch axis stops this far short of the shaft's aim point (mm; the
tool tip is 9.1 mm further on)."""

TOOL_TIP_BEHIND_RCM_M = -(psm.PSM_DH[2].offset + psm.PSM_DH[3].d_m)
"""The wrist pitch axis (DH frame 4; the tool_tip site is 9.1 mm beyond it at frame 6) is
outer_insertion - 0.0156 m from the RCM along the shaft (DH: insertion offset -0.4318 m
plus tool length 0.4162 m)."""

FORCEPS_AIM_BEYOND_RADIUS_MM = 5.0

PSM_OVERVIEW_DISTANCE_M = 0.8
"""Distance of the overview camera from its target in a PSM scene."""


def _template_without_arm() -> mujoco.MjSpec:
    from stitchsim.robot.scene import ARM_INCLUDE, SCENE_TEMPLATE_FILE

    text = SCENE_TEMPLATE_FILE.read_text()
    if ARM_INCLUDE not in text:
        raise RuntimeError(f"{SCENE_TEMPLATE_FILE} no longer contains {ARM_INCLUDE}")
    spec = mujoco.MjSpec.from_string(text.replace(ARM_INCLUDE, ""))
    spec.compiler.degree = False
    spec.delete(spec.body("pedestal"))
    return spec


def shaft_direction_of(port_mm: tuple[float, float, float],
                       direction: tuple[float, float, float] | None,
                       aim_mm: tuple[float, float, float]) -> NDArray[np.float64]:
    """(3,) unit nominal shaft direction in tissue axes: ``direction`` normalised, or from
    the port toward ``aim_mm`` (tissue coordinates, mm).

    Args:
        port_mm: (x_t, y_t, n_t) of the port, tissue coordinates, mm.
        direction: the configured shaft direction, tissue axes, any length; None: toward
            ``aim_mm``.
        aim_mm: (x_t, y_t, n_t) of the shaft's aim point, tissue coordinates, mm.

    Returns:
        (3,) float, unit, tissue axes.

    Raises:
        InputError: the direction has zero length (the port on the aim point).
    """
    d = np.asarray(direction if direction is not None else np.subtract(aim_mm, port_mm),
                   dtype=float)
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        raise InputError(f"robot.port_mm: the port {list(port_mm)} is on the shaft's aim point")
    return d / length


def _place_psm(spec: mujoco.MjSpec, frame: TissueFrame, prefix: str, tool: str,
               port_mm: tuple[float, float, float], direction: NDArray[np.float64],
               opening_m: float = 0.005, width_m: float | None = None,
               geom_group: int | None = None) -> NDArray[np.float64]:
    """Add a PSM with its RCM at the port and its port marker (its geoms in ``geom_group``
    if given); returns the port (world, m)."""
    tissue_R_rcm = psm.rcm_rotation_in_tissue(direction)
    position, _ = frame.body_pose_to_world(port_mm, tissue_R_rcm)
    world_R_rcm = frame.world_R_tissue @ tissue_R_rcm
    base = psm.add_psm(spec, prefix=prefix, tool=tool, position_m=position,
                       world_R_rcm=world_R_rcm, forceps_opening_m=opening_m,
                       forceps_width_m=width_m)
    psm.add_port_marker(spec, f"{prefix}port", position, world_R_rcm)
    if geom_group is not None:
        for geom in [*base.find_all(mujoco.mjtObj.mjOBJ_GEOM), spec.geom(f"{prefix}port")]:
            geom.group = geom_group
    return position


def _home_insertion(port_mm: tuple[float, float, float], aim_mm: tuple[float, float, float]
                    ) -> float:
    distance = float(np.linalg.norm(np.subtract(aim_mm, port_mm))) - HOME_STANDOFF_MM
    return distance * MM_TO_M + TOOL_TIP_BEHIND_RCM_M


def _move_overview_closer(spec: mujoco.MjSpec) -> None:
    """The PSMs are small beside the table: the overview camera (aimed as for the Panda, at
    OVERVIEW_DISTANCE_M) moves along its line of sight to PSM_OVERVIEW_DISTANCE_M."""
    from stitchsim.robot.scene import OVERVIEW_DISTANCE_M

    camera = spec.camera("overview")
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, np.asarray(camera.quat, dtype=float))
    forward = -rotation.reshape(3, 3)[:, 2]
    camera.pos = np.asarray(camera.pos) + (OVERVIEW_DISTANCE_M - PSM_OVERVIEW_DISTANCE_M) * forward


def _psm_geoms(model: mujoco.MjModel, prefix: str) -> list[int]:
    """The colliding geoms of the PSM whose names start with ``prefix`` (its base subtree)."""
    from stitchsim.robot.scene import _subtree_bodies

    bodies = _subtree_bodies(model, model.body(f"{prefix}base").id)
    return [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies
            and (model.geom_contype[g] or model.geom_conaffinity[g])]


def build_psm_scene(block, config: RobotConfig, direction: int,
                    bite_point_mm: tuple[float, float],
                    edit_spec: Callable[[mujoco.MjSpec], None] | None, needle,
                    grasp_width_mm: float | None):
    """stitchsim.robot.scene.build_scene for ``config.kind == "psm"`` (same arguments, same
    RobotScene contract; see the module docstring).

    Args:
        block: the ``TissueBlock`` (mm).
        config: the robot: its ports, shaft directions and grasp angle.
        direction: -1 for a clockwise stitch (theta decreasing), +1 counter-clockwise.
        bite_point_mm: (x_t, y_t) on the top surface, tissue plane, mm: the close-up
            camera's aim and the needle arm's default shaft aim.
        edit_spec: called with the spec just before it is compiled (None: nothing).
        needle: the ``NeedleGeometry`` the driver holds.
        grasp_width_mm: the forceps' jaw width, mm, for a second PSM; None: one arm.

    Returns:
        The compiled ``RobotScene``.

    Raises:
        InputError: a port on its shaft's aim point, a grasp width not > 0, or a grasp
            angle off the needle.
    """
    from stitchsim.robot.scene import (
        ENVIRONMENT_GEOMS,
        RobotScene,
        _actuated_joints,
        _aim_cameras,
        _resize_environment,
    )

    spec = _template_without_arm()
    bench = spec.body("bench")
    frame = TissueFrame.from_pose(bench.pos, bench.quat, block.width_mm, block.height_mm,
                                  block.thickness_mm)
    _resize_environment(spec, block)
    two = grasp_width_mm is not None
    prefix = NEEDLE_PREFIX_TWO_ARMS if two else ""
    aim = (float(bite_point_mm[0]), float(bite_point_mm[1]), 0.0)
    d = shaft_direction_of(config.port_mm, config.shaft_direction, aim)
    port = _place_psm(spec, frame, prefix, psm.TOOL_NEEDLE_DRIVER, config.port_mm, d)
    home = psm.home_q(_home_insertion(config.port_mm, aim))
    _build_needle(spec, needle, config.grasp_from_swage_rad, direction)
    grasper_port = None
    if two:
        if not (math.isfinite(grasp_width_mm) and grasp_width_mm > 0.0):
            raise InputError(f"grasp: width_mm must be > 0, got {grasp_width_mm!r}")
        grasper = config.grasper
        grasp_aim = (aim[0] - needle.radius_mm - FORCEPS_AIM_BEYOND_RADIUS_MM, aim[1], 0.0)
        d2 = shaft_direction_of(grasper.port_mm, grasper.shaft_direction, grasp_aim)
        grasper_port = _place_psm(spec, frame, GRASPER_PREFIX, psm.TOOL_FORCEPS,
                                  grasper.port_mm, d2, opening_m=block.thickness_mm * MM_TO_M,
                                  width_m=grasp_width_mm * MM_TO_M,
                                  geom_group=GRASPER_GEOM_GROUP)
        home = np.concatenate([home, psm.home_q(_home_insertion(grasper.port_mm, grasp_aim))])
    spec.add_key(name="home", qpos=home.tolist(), ctrl=home.tolist())
    _aim_cameras(spec, frame, block, bite_point_mm, port, grasper_port)
    _move_overview_closer(spec)
    if edit_spec is not None:
        edit_spec(spec)
    model = spec.compile()

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    frame = TissueFrame.from_model(model, data, block.width_mm, block.height_mm,
                                   block.thickness_mm)
    joint_ids = _actuated_joints(model)
    prefixes = (prefix, GRASPER_PREFIX) if two else (prefix,)
    velocity_limits = np.concatenate([
        np.asarray(model.numeric(f"{p}joint_velocity_limit").data, dtype=float)
        for p in prefixes])
    environment = [model.geom(name).id for name in ENVIRONMENT_GEOMS]
    arm_geoms = [_psm_geoms(model, p) for p in prefixes]
    pairs = [(a, e) for geoms in arm_geoms for a in geoms for e in environment]
    owner = [k for k, geoms in enumerate(arm_geoms) for _ in geoms for _ in environment]
    arm_pairs = ([(a, g) for a in arm_geoms[0] for g in arm_geoms[1]] if two else [])
    joint_names = tuple(model.joint(int(j)).name for j in joint_ids)
    arm_columns = {"needle": np.arange(len(psm.JOINT_NAMES), dtype=np.int64)}
    forceps = None
    if two:
        arm_columns["grasper"] = np.arange(len(psm.JOINT_NAMES), 2 * len(psm.JOINT_NAMES),
                                           dtype=np.int64)
        forceps = Forceps(
            grasp_centre_site=model.site("grasp_centre").id,
            jaw_tip_sites=(model.site("grasp_jaw_tip_near").id,
                           model.site("grasp_jaw_tip_far").id),
            body=model.body("forceps").id,
            width_mm=float(grasp_width_mm),
            opening_mm=float(block.thickness_mm),
        )
    centre_site = model.site("needle_centre").id
    tip_site = model.site("needle_tip").id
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
        collision_pairs=np.array(pairs, dtype=np.int64).reshape(-1, 2),
        needle_centre_site=centre_site,
        needle_tip_site=tip_site,
        needle_grasp_site=model.site("needle_grasp").id,
        flange_site=model.site(f"{prefix}flange").id,
        needle_body=model.body("needle").id,
        needle_radius_m=float(np.linalg.norm(data.site_xpos[tip_site]
                                             - data.site_xpos[centre_site])),
        needle=needle,
        spec=spec,
        arm_columns=arm_columns,
        collision_pair_arm=np.array(owner, dtype=np.int64),
        arm_pairs=np.array(arm_pairs, dtype=np.int64).reshape(-1, 2),
        grasper=forceps,
    )


def port_sites(scene) -> dict[str, int]:
    """arm name -> the rcm site id of its PSM, for a PSM scene.

    Args:
        scene: a ``RobotScene`` built for ``kind = "psm"``.

    Returns:
        {"needle": id} or, with two arms, {"needle": id, "grasper": id}.
    """
    model = scene.model
    two = "grasper" in scene.arm_columns
    out = {"needle": model.site(f"{NEEDLE_PREFIX_TWO_ARMS if two else ''}rcm").id}
    if two:
        out["grasper"] = model.site(f"{GRASPER_PREFIX}rcm").id
    return out
