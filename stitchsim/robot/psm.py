"""The dVRK patient-side manipulator (PSM) with the large needle driver, built with MjSpec.

The kinematics are the dVRK's published modified Denavit-Hartenberg table (Craig's
convention, as the dVRK's cisstRobot evaluates it): frame i is frame i-1 moved by

    Rot_x(alpha_i) Trans_x(a_i) Rot_z(theta_i + q_i + offset_i) Trans_z(d_i)     (revolute)
    Rot_x(alpha_i) Trans_x(a_i) Rot_z(theta_i) Trans_z(d_i + q_i + offset_i)     (prismatic)

and the tool tip is frame 6 times the tool's ``tooltip-offset``. Frame 0 is the PSM's base
frame, whose origin is the remote centre of motion (RCM): the first three rows have a = d = 0,
so frames 0 to 3 share that origin and the insertion moves frame 3 along its own z axis, the
shaft axis. The chain here starts at the RCM (body ``base``, site ``rcm``), so the shaft axis
passes through the port for every joint vector by construction.

Each DH row becomes one body (modified DH puts the joint at the body's origin, about or along
its z axis): body pos = (a, -sin(alpha) d0, cos(alpha) d0), quat = Rot_x(alpha) Rot_z(theta0),
with theta0 = theta + offset, d0 = d for a revolute joint and theta0 = theta, d0 = d + offset
for a prismatic one; the joint (hinge or slide, axis z) then adds q.

Source of every number marked [dVRK] (repository, path, commit):
    jhu-dvrk/sawIntuitiveResearchKit, share/psm-large-needle-driver.json,
    commit 0dc0773fe1469cadd1f1c2dc4e8c9cd5ee85765d
    ("DH" links, "tooltip-offset", "tool-joint-limit", "tool-torque-limit"; the first three
    rows and the insertion range are the arm's, the last three the tool 400006's; the same
    DH rows, effort limits and pitch, insertion, roll, wrist and jaw ranges are in
    share/kinematic/psm.json and share/tool/LARGE_NEEDLE_DRIVER_400006.json at commit
    172fde2d56c363a8efee975a582ccb1f3868bb66, whose outer_yaw range is +-270 deg; the
    model keeps the +-91 deg of "tool-joint-limit").
and [dVRK-v] the joint speed limits of the dVRK's joint trajectory generator:
    jhu-dvrk/sawIntuitiveResearchKit, core/components/code/mtsIntuitiveResearchKitPSM.cpp,
    commit 0210eb1a2a77de185db367803dbbad2cc37bde7b (Init: m_trajectory_j.v_max).
and [dVRK-pid] the position servo's gains:
    jhu-dvrk/sawIntuitiveResearchKit, share/pid/sawControllersPID-PSM.json,
    commit 67fe13fc53f9bcfccbaec8897df772a788db186a.
[EST] marks own estimates (geometry, masses, motor inertia): stated where used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

JOINT_NAMES = ("outer_yaw", "outer_pitch", "outer_insertion", "outer_roll",
               "outer_wrist_pitch", "outer_wrist_yaw", "jaw")
"""The PSM's joints in the dVRK's order and with the dVRK's names (the last is the jaw)."""

INSERTION_JOINT = "outer_insertion"
WRIST_JOINTS = ("outer_wrist_pitch", "outer_wrist_yaw")


@dataclass(frozen=True)
class DhRow:
    """One row of a modified DH table: lengths m, angles rad.

    Attributes:
        alpha_rad: twist about the previous x axis.
        a_m: length along the previous x axis.
        theta_rad: fixed rotation about z.
        d_m: fixed translation along z.
        prismatic: True if the joint translates along z, False if it turns about z.
        offset: joint offset, added to q (rad for a revolute joint, m for a prismatic one).
    """

    alpha_rad: float
    a_m: float
    theta_rad: float
    d_m: float
    prismatic: bool
    offset: float


PSM_DH: tuple[DhRow, ...] = (
    # [dVRK] "DH" "links" 1-6, as printed in the file (alpha 1.5708, not pi/2)
    DhRow(1.5708, 0.0, 0.0, 0.0, False, 1.5708),      # outer_yaw
    DhRow(-1.5708, 0.0, 0.0, 0.0, False, -1.5708),    # outer_pitch
    DhRow(1.5708, 0.0, 0.0, 0.0, True, -0.4318),      # outer_insertion (RCM to tool origin)
    DhRow(0.0, 0.0, 0.0, 0.4162, False, 0.0),         # outer_roll (tool length 0.4162 m)
    DhRow(-1.5708, 0.0, 0.0, 0.0, False, -1.5708),    # outer_wrist_pitch
    DhRow(-1.5708, 0.0091, 0.0, 0.0, False, -1.5708),  # outer_wrist_yaw (pitch to yaw 9.1 mm)
)

TOOLTIP_OFFSET = np.array([[0.0, -1.0, 0.0],
                           [0.0, 0.0, 1.0],
                           [-1.0, 0.0, 0.0]])
"""[dVRK] "tooltip-offset": frame6_R_tooltip (no translation): the tool tip frame at the
wrist yaw axis, z along the jaws, y the jaws' opening direction, x = -z_6 (the jaw hinge)."""

JOINT_LOWER = (-91.0, -53.0, 0.0, -260.0, -80.0, -80.0, -20.0)
JOINT_UPPER = (91.0, 53.0, 240.0, 260.0, 80.0, 80.0, 80.0)
"""[dVRK] "tool-joint-limit", degrees (millimetres for outer_insertion)."""

JOINT_RANGE = np.array([
    [math.radians(low), math.radians(high)] if name != INSERTION_JOINT
    else [low * 1e-3, high * 1e-3]
    for name, low, high in zip(JOINT_NAMES, JOINT_LOWER, JOINT_UPPER, strict=True)
])
"""(7, 2) joint ranges in the dVRK's units: rad, and m for outer_insertion."""

EFFORT_LIMIT = (4.97, 4.97, 14.81, 0.33, 0.25, 0.20, 0.16)
"""[dVRK] "tool-torque-limit": N m, N for outer_insertion."""

VELOCITY_LIMIT = (math.radians(90.0), math.radians(90.0), 0.2,
                  math.radians(3 * 360.0), math.radians(3 * 360.0), math.radians(3 * 360.0),
                  math.radians(3 * 360.0))
"""[dVRK-v] joint speed limits: 90 deg/s (yaw, pitch), 0.2 m/s (insertion), 3 x 360 deg/s
(roll, wrist pitch, wrist yaw, jaw)."""

SERVO_KP = (200.0, 200.0, 8000.0, 6.0, 6.0, 6.0, 6.0)
SERVO_KV = (12.0, 8.0, 300.0, 0.09, 0.09, 0.09, 0.09)
"""[dVRK-pid] the dVRK's joint-space PID gains for the PSM, "p_gain" (N m/rad; N/m for
outer_insertion) and "d_gain" (N m s/rad; N s/m), "i_gain" 0, per joint by name."""

ARMATURE = (0.02, 0.02, 0.5, 1e-4, 1e-4, 1e-4, 1e-4)
"""[EST] reflected motor inertia per joint (kg m^2; kg for the insertion)."""

SHAFT_RADIUS_M = 0.004
"""[EST] the 8 mm instrument shaft."""

SHAFT_SEGMENTS = 8
"""The shaft (tool length 0.4162 m) as capsules, so that the closest one can be named."""

WRIST_RADIUS_M = 0.003
JAW_LENGTH_M = 0.010
GRASP_FROM_TOOL_TIP_M = 0.005
"""[EST] the jaws hold the needle 5 mm distal of the wrist yaw axis (the jaws are 10 mm long)."""

JAW_HALF_SIZE_M = (0.0004, 0.0012, 0.5 * JAW_LENGTH_M)
"""[EST] half sizes of a jaw blade (thickness, width, length) in the jaws frame."""

HOUSING_HALF_SIZE_M = (0.035, 0.03, 0.04)
"""[EST] the instrument's housing (the back end on the sterile adapter), a box."""

LINK_MASS_KG = (0.4, 0.4, 0.3)
"""[EST] masses of the yaw, pitch and insertion stages, as point masses at the RCM side of
the chain (the remote-centre mechanism is not modelled; it is mechanically balanced)."""

STEEL_DENSITY_KG_M3 = 7850.0
"""[EST] the shaft, the wrist and the jaws are steel; their masses come from the geoms."""

WRIST_MASS_KG = 0.002
"""[EST] the wrist yaw link (the jaws' pulley), as a point mass."""

PSM_RGBA = (0.82, 0.84, 0.88, 1.0)
SHAFT_RGBA = (0.15, 0.15, 0.17, 1.0)
JAW_RGBA = (0.7, 0.72, 0.76, 1.0)
FORCEPS_JAW_RGBA = (0.35, 0.55, 0.85, 1.0)
PORT_RGBA = (0.2, 0.7, 1.0, 0.45)
PORT_RADIUS_M = 0.009
PORT_HALF_LENGTH_M = 0.006

ARM_CONTYPE = 2
ARM_CONAFFINITY = 1

TOOL_NEEDLE_DRIVER = "needle_driver"
TOOL_FORCEPS = "forceps"

FORCEPS_JAW_TILT_DEG = 30.0
"""The forceps' jaws point down (-y_t) tilted this far toward +x_t (from the free-edge side)."""


def _axis_quat(axis: int, angle_rad: float) -> NDArray[np.float64]:
    """Quaternion (w, x, y, z) of a rotation by angle_rad about coordinate axis 0, 1 or 2."""
    quat = np.zeros(4)
    quat[0] = math.cos(0.5 * angle_rad)
    quat[1 + axis] = math.sin(0.5 * angle_rad)
    return quat


def _quat_mul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.empty(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _mat_quat(rotation: ArrayLike) -> NDArray[np.float64]:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).ravel())
    return quat


def dh_body_pose(row: DhRow) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The fixed part of a modified DH row as a MuJoCo body pose in its parent.

    Args:
        row: the DH row (lengths m, angles rad).

    Returns:
        pos (3,) m = (a, -sin(alpha) d0, cos(alpha) d0) and quat (4,) w x y z =
        Rot_x(alpha) Rot_z(theta0), with (theta0, d0) = (theta + offset, d) for a revolute
        joint and (theta, d + offset) for a prismatic one (see the module docstring); both
        in the parent body's frame.
    """
    theta0 = row.theta_rad + (0.0 if row.prismatic else row.offset)
    d0 = row.d_m + (row.offset if row.prismatic else 0.0)
    pos = np.array([row.a_m, -math.sin(row.alpha_rad) * d0, math.cos(row.alpha_rad) * d0])
    quat = _quat_mul(_axis_quat(0, row.alpha_rad), _axis_quat(2, theta0))
    return pos, quat


def jaws_rotation_in_tooltip(tool: str) -> NDArray[np.float64]:
    """(3, 3) tooltip_R_jaws: the frame of the tool's grasp point in the tool tip frame.

    Needle driver: the contract of stitchsim.robot.scene's body ``jaws``: x = the needle's
    radial direction at the grasp = the jaws' opening direction y_tip, z = the needle axis =
    the jaws' direction z_tip, y = z x x = -x_tip (the wire lies along the jaw hinge).

    Forceps: the grasp_centre frame (x_t, y_t, n_t at the target) in which the jaws point
    along d = (sin b, -cos b, 0) (down, tilted b = FORCEPS_JAW_TILT_DEG toward +x_t) and open
    along n_t: z_tip = d, y_tip = n_t, x_tip = y_tip x z_tip; tooltip_R_jaws is the
    transpose of [x_tip y_tip z_tip].

    Args:
        tool: TOOL_NEEDLE_DRIVER or TOOL_FORCEPS.

    Returns:
        (3, 3) float, the grasp frame's axes as columns in the tool tip frame.

    Raises:
        ValueError: an unknown tool.
    """
    if tool == TOOL_NEEDLE_DRIVER:
        return np.array([[0.0, -1.0, 0.0],
                         [1.0, 0.0, 0.0],
                         [0.0, 0.0, 1.0]])
    if tool != TOOL_FORCEPS:
        raise ValueError(f"unknown PSM tool {tool!r}")
    tilt = math.radians(FORCEPS_JAW_TILT_DEG)
    z_tip = np.array([math.sin(tilt), -math.cos(tilt), 0.0])
    y_tip = np.array([0.0, 0.0, 1.0])
    jaws_R_tooltip = np.column_stack([np.cross(y_tip, z_tip), y_tip, z_tip])
    return jaws_R_tooltip.T


def build_psm_spec(tool: str = TOOL_NEEDLE_DRIVER, home_insertion_m: float = 0.1,
                   forceps_opening_m: float = 0.005, prefix: str = "") -> mujoco.MjSpec:
    """The PSM (add_psm) at the world origin, as a stand-alone MjSpec with keyframe ``home``
    (home_q(home_insertion_m)): the RCM frame is the world frame.

    Args:
        tool: TOOL_NEEDLE_DRIVER or TOOL_FORCEPS.
        home_insertion_m: outer_insertion at ``home``, m (clipped to its range).
        forceps_opening_m: distance between the forceps blades' inner faces, m.
        prefix: prepended to the arm's own names (see add_psm).

    Returns:
        The uncompiled spec (angles in radians).

    Raises:
        ValueError: an unknown tool.
    """
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.modelname = "stitchsim_psm"
    add_psm(spec, prefix=prefix, tool=tool, forceps_opening_m=forceps_opening_m)
    home = home_q(home_insertion_m)
    spec.add_key(name="home", qpos=home.tolist(), ctrl=home.tolist())
    return spec


def add_psm(spec: mujoco.MjSpec, prefix: str = "", tool: str = TOOL_NEEDLE_DRIVER,
            position_m: ArrayLike = (0.0, 0.0, 0.0), world_R_rcm: ArrayLike | None = None,
            forceps_opening_m: float = 0.005, forceps_width_m: float | None = None,
            ) -> mujoco.MjsBody:
    """Add the PSM chain from the RCM to the tool's grasp point to ``spec``'s world body.

    Bodies: ``{prefix}base`` (the RCM frame = DH frame 0 at ``position_m`` with axes
    ``world_R_rcm`` (default identity), site ``{prefix}rcm``), one body per DH row
    ``{prefix}<joint>_link`` carrying the joint ``{prefix}<joint>`` (the dVRK's names), the
    site ``{prefix}tool_tip`` (frame 6 with the tooltip offset) and the grasp body:
    ``jaws`` for the needle driver (the contract of stitchsim.robot.scene: the needle is
    attached there; blades ``jaw_upper`` / ``jaw_lower`` close on the wire) or ``forceps``
    with the site ``grasp_centre`` and the jaw tip sites ``grasp_jaw_tip_near`` /
    ``grasp_jaw_tip_far``. The hinge ``{prefix}jaw`` opens one blade about the jaw hinge
    axis. Also: site ``{prefix}flange`` at the tool's origin (DH frame 3, the sterile
    adapter), numeric ``{prefix}joint_velocity_limit``, one position actuator
    ``{prefix}<joint>_servo`` per joint (forcerange = the effort limit). Returns the base.

    Args:
        spec: the spec to add to (its compiler must use radians).
        prefix: prepended to the arm's own names (e.g. "psm1_"); the grasp body and its
            sites keep their fixed names.
        tool: TOOL_NEEDLE_DRIVER or TOOL_FORCEPS.
        position_m: (3,) the RCM in the world, m.
        world_R_rcm: (3, 3) the RCM frame's axes as columns in world axes (None:
            identity).
        forceps_opening_m: distance between the forceps blades' inner faces, m.
        forceps_width_m: the forceps blades' width, m (None: 2 JAW_HALF_SIZE_M[1]).

    Returns:
        The base body ``{prefix}base``.

    Raises:
        ValueError: an unknown tool.
    """
    rotation = np.eye(3) if world_R_rcm is None else np.asarray(world_R_rcm, dtype=float)
    base = spec.worldbody.add_body(name=f"{prefix}base", pos=np.asarray(position_m, float),
                                   quat=_mat_quat(rotation), gravcomp=1.0)
    base.add_site(name=f"{prefix}rcm", size=[0.002, 0, 0], rgba=[0.0, 0.6, 1.0, 1.0])
    parent = base
    bodies = []
    for index, row in enumerate(PSM_DH):
        name = prefix + JOINT_NAMES[index]
        pos, quat = dh_body_pose(row)
        body = parent.add_body(name=f"{name}_link", pos=pos, quat=quat, gravcomp=1.0)
        low, high = JOINT_RANGE[index]
        body.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_SLIDE if row.prismatic else mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0], range=[low, high], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=ARMATURE[index], damping=0.0, actgravcomp=1,
            actfrcrange=[-EFFORT_LIMIT[index], EFFORT_LIMIT[index]],
            actfrclimited=mujoco.mjtLimited.mjLIMITED_TRUE)
        if index < len(LINK_MASS_KG):
            body.mass = LINK_MASS_KG[index]
            body.inertia = [1e-4, 1e-4, 1e-4]
            body.ipos = [0.0, 0.0, 0.0]  # a defined inertial frame: written by to_xml
            body.explicitinertial = True
        bodies.append(body)
        parent = body
    _add_link_geoms(bodies, prefix)
    yaw_link = bodies[5]
    yaw_link.add_site(name=f"{prefix}tool_tip", quat=_mat_quat(TOOLTIP_OFFSET),
                      size=[0.001, 0, 0], rgba=[1.0, 0.5, 0.0, 1.0])
    jaws_rotation = TOOLTIP_OFFSET @ jaws_rotation_in_tooltip(tool)
    grasp_pos = TOOLTIP_OFFSET[:, 2] * GRASP_FROM_TOOL_TIP_M
    name = "jaws" if tool == TOOL_NEEDLE_DRIVER else "forceps"
    jaws = yaw_link.add_body(name=name, pos=grasp_pos, quat=_mat_quat(jaws_rotation),
                             gravcomp=1.0)
    # the tool tip (jaw hinge) in the jaws frame, and the hinge axis x_tip there
    jaws_R_tooltip = jaws_rotation_in_tooltip(tool).T
    hinge_in_jaws = -jaws_R_tooltip[:, 2] * GRASP_FROM_TOOL_TIP_M
    hinge_axis = jaws_R_tooltip[:, 0]
    if tool == TOOL_NEEDLE_DRIVER:
        _add_driver_jaws(jaws, hinge_in_jaws, hinge_axis, prefix)
    else:
        width = 2.0 * JAW_HALF_SIZE_M[1] if forceps_width_m is None else forceps_width_m
        _add_forceps_jaws(jaws, hinge_in_jaws, hinge_axis, forceps_opening_m, width, prefix)
    bodies[2].add_site(name=f"{prefix}flange", size=[0.003, 0, 0], rgba=[1.0, 0.0, 0.0, 1.0])
    for index, joint in enumerate(JOINT_NAMES):
        low, high = JOINT_RANGE[index]
        actuator = spec.add_actuator(name=f"{prefix}{joint}_servo", target=prefix + joint,
                                     trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=SERVO_KP[index], kv=SERVO_KV[index])
        actuator.ctrlrange = [low, high]
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-EFFORT_LIMIT[index], EFFORT_LIMIT[index]]
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    spec.add_numeric(name=f"{prefix}joint_velocity_limit", data=list(VELOCITY_LIMIT))
    return base


def home_q(insertion_m: float) -> NDArray[np.float64]:
    """(7,) the start posture: the shaft along its nominal direction, the wrist straight,
    the jaws closed, outer_insertion = insertion_m clipped to its range.

    Args:
        insertion_m: the wanted outer_insertion, m.

    Returns:
        (7,) float, in JOINT_NAMES order: rad, m for outer_insertion.
    """
    q = np.zeros(len(JOINT_NAMES))
    low, high = JOINT_RANGE[2]
    q[2] = min(max(insertion_m, low), high)
    return q


def _add_link_geoms(bodies: list[mujoco.MjsBody], prefix: str) -> None:
    """Shaft, housing and wrist geoms [EST] (contype 2, conaffinity 1: they touch the
    environment). Frame 4 (outer_roll) has its origin at the wrist pitch axis and its z
    axis along the shaft toward the tip; the shaft runs back from there by the tool length
    0.4162 m to the tool origin, frame 3 (the sterile adapter on the insertion stage)."""
    insertion, roll, pitch = bodies[2], bodies[3], bodies[4]
    common = dict(contype=ARM_CONTYPE, conaffinity=ARM_CONAFFINITY, group=1,
                  density=STEEL_DENSITY_KG_M3)
    insertion.add_geom(name=f"{prefix}tool_housing", type=mujoco.mjtGeom.mjGEOM_BOX,
                       pos=[0.0, 0.0, -HOUSING_HALF_SIZE_M[2]], size=list(HOUSING_HALF_SIZE_M),
                       rgba=list(PSM_RGBA), contype=ARM_CONTYPE, conaffinity=ARM_CONAFFINITY,
                       group=1, density=0.0)
    tool_length = PSM_DH[3].d_m
    stations = np.linspace(-tool_length, -WRIST_RADIUS_M, SHAFT_SEGMENTS + 1)
    for index, (start, end) in enumerate(zip(stations[:-1], stations[1:], strict=True)):
        roll.add_geom(name=f"{prefix}shaft_{index}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[0.0, 0.0, start, 0.0, 0.0, end], size=[SHAFT_RADIUS_M, 0, 0],
                      rgba=list(SHAFT_RGBA), **common)
    # the wrist: pitch axis (frame 5 origin) to the yaw axis, a = 9.1 mm along x_5
    pitch.add_geom(name=f"{prefix}wrist_clevis", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                   fromto=[0.0, 0.0, 0.0, PSM_DH[5].a_m, 0.0, 0.0],
                   size=[WRIST_RADIUS_M, 0, 0], rgba=list(JAW_RGBA), contype=0,
                   conaffinity=0, group=1, density=STEEL_DENSITY_KG_M3)
    yaw = bodies[5]
    yaw.mass = WRIST_MASS_KG
    yaw.inertia = [1e-8, 1e-8, 1e-8]
    yaw.ipos = [0.0, 0.0, 0.0]
    yaw.explicitinertial = True


def _add_driver_jaws(jaws: mujoco.MjsBody, hinge: NDArray[np.float64],
                     axis: NDArray[np.float64], prefix: str) -> None:
    """Needle-driver blades on either side of the wire (along x of the jaws frame); the
    upper one on the hinge ``jaw``. stitchsim.robot.scene moves them to touch the wire."""
    half = list(JAW_HALF_SIZE_M)
    centre_z = -GRASP_FROM_TOOL_TIP_M + half[2]
    jaws.add_geom(name="jaw_lower", type=mujoco.mjtGeom.mjGEOM_BOX,
                  pos=[-0.00075, 0.0, centre_z], size=half, contype=0, conaffinity=0,
                  group=1, density=STEEL_DENSITY_KG_M3, rgba=list(JAW_RGBA))
    blade = jaws.add_body(name=f"{prefix}jaw_blade", gravcomp=1.0)
    _add_jaw_joint(blade, hinge, axis, prefix)
    blade.add_geom(name="jaw_upper", type=mujoco.mjtGeom.mjGEOM_BOX,
                   pos=[0.00075, 0.0, centre_z], size=half, contype=0, conaffinity=0,
                   group=1, density=STEEL_DENSITY_KG_M3, rgba=list(JAW_RGBA))


def _add_jaw_joint(blade: mujoco.MjsBody, hinge: NDArray[np.float64],
                   axis: NDArray[np.float64], prefix: str) -> None:
    low, high = JOINT_RANGE[6]
    blade.add_joint(name=f"{prefix}jaw", type=mujoco.mjtJoint.mjJNT_HINGE, pos=hinge, axis=axis,
                    range=[low, high], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                    armature=ARMATURE[6], actgravcomp=1,
                    actfrcrange=[-EFFORT_LIMIT[6], EFFORT_LIMIT[6]],
                    actfrclimited=mujoco.mjtLimited.mjLIMITED_TRUE)


def _add_forceps_jaws(forceps: mujoco.MjsBody, hinge: NDArray[np.float64],
                      axis: NDArray[np.float64], opening_m: float, width_m: float,
                      prefix: str) -> None:
    """Forceps blades closing along n_t (z of the grasp frame) on a fold of the top surface:
    their inner faces opening_m apart, reaching 3 mm below the surface; site grasp_centre
    at the frame's origin (on the surface, between the blades)."""
    half_thickness = JAW_HALF_SIZE_M[0]
    half = [0.5 * width_m, 0.5 * JAW_LENGTH_M, half_thickness]
    blade_z = 0.5 * opening_m + half_thickness
    forceps.add_site(name="grasp_centre", size=[0.001, 0, 0], rgba=[0.0, 1.0, 1.0, 1.0])
    for name, sign, body in (("near", -1.0, forceps), ("far", 1.0, None)):
        if body is None:
            body = forceps.add_body(name=f"{prefix}jaw_blade", gravcomp=1.0)
            _add_jaw_joint(body, hinge, axis, prefix)
        body.add_geom(name=f"grasp_jaw_{name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      pos=[0.0, 0.002, sign * blade_z], size=half, contype=0,
                      conaffinity=0, group=1, density=STEEL_DENSITY_KG_M3,
                      rgba=list(FORCEPS_JAW_RGBA))
        body.add_site(name=f"grasp_jaw_tip_{name}", pos=[0.0, -0.003, sign * blade_z],
                      size=[0.0006, 0, 0], rgba=[1.0, 1.0, 0.0, 1.0])


def rcm_rotation_in_tissue(shaft_direction: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) tissue_R_rcm: the PSM base frame (DH frame 0) in tissue axes.

    At q = 0 the shaft points along -z_0 and the outer yaw axis is -y_0 (the DH table). With
    d the unit nominal shaft direction (tissue axes): z_0 = -d; the yaw axis u is y_t (up)
    made orthogonal to d (x_t if d is vertical), y_0 = -u, x_0 = y_0 x z_0.

    Args:
        shaft_direction: (3,) float, the nominal shaft direction d, tissue axes (x_t, y_t,
            n_t), any length (normalised here).

    Returns:
        (3, 3) float, x_0, y_0, z_0 as columns in tissue axes.
    """
    d = np.asarray(shaft_direction, dtype=float)
    d = d / np.linalg.norm(d)
    up = np.array([0.0, 1.0, 0.0])
    if abs(d @ up) > 1.0 - 1e-9:
        up = np.array([1.0, 0.0, 0.0])
    u = up - (up @ d) * d
    u /= np.linalg.norm(u)
    z0, y0 = -d, -u
    return np.column_stack([np.cross(y0, z0), y0, z0])


def add_port_marker(spec: mujoco.MjSpec, name: str, position_m: ArrayLike,
                    world_R_rcm: NDArray[np.float64]) -> None:
    """A fixed translucent cannula ring at the port (the RCM), across the nominal shaft
    direction: visual only (contype = conaffinity = 0, geom group 1).

    Args:
        spec: the spec to add the body and geom ``name`` to (on its world body).
        name: the body's and geom's name.
        position_m: (3,) float, the port, world frame, m.
        world_R_rcm: (3, 3) float, the RCM frame's axes as columns in world axes (the
            cylinder's axis is z_0, the shaft direction).
    """
    body = spec.worldbody.add_body(name=name, pos=np.asarray(position_m, dtype=float),
                                   quat=_mat_quat(world_R_rcm))
    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[PORT_RADIUS_M, PORT_HALF_LENGTH_M, 0], contype=0, conaffinity=0,
                  group=1, rgba=list(PORT_RGBA))

