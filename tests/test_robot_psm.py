"""The dVRK PSM model (stitchsim.robot.psm) against the dVRK's published kinematics.

The modified-DH table, the tooltip offset and the joint limits below are typed in from
jhu-dvrk/sawIntuitiveResearchKit, share/psm-large-needle-driver.json (commit
0dc0773fe1469cadd1f1c2dc4e8c9cd5ee85765d), not imported from the builder, so that a wrong
number in the builder fails here.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from stitchsim.robot import psm

# alpha, A, theta, D (rad, m), prismatic, offset (rad or m): the file's "DH" "links"
DVRK_DH = (
    (1.5708, 0.0, 0.0, 0.0, False, 1.5708),
    (-1.5708, 0.0, 0.0, 0.0, False, -1.5708),
    (1.5708, 0.0, 0.0, 0.0, True, -0.4318),
    (0.0, 0.0, 0.0, 0.4162, False, 0.0),
    (-1.5708, 0.0, 0.0, 0.0, False, -1.5708),
    (-1.5708, 0.0091, 0.0, 0.0, False, -1.5708),
)
DVRK_TOOLTIP_OFFSET = np.array([[0.0, -1.0, 0.0, 0.0],
                                [0.0, 0.0, 1.0, 0.0],
                                [-1.0, 0.0, 0.0, 0.0],
                                [0.0, 0.0, 0.0, 1.0]])
# "tool-joint-limit", degrees (mm for the insertion)
DVRK_LOWER = (-91.0, -53.0, 0.0, -260.0, -80.0, -80.0, -20.0)
DVRK_UPPER = (91.0, 53.0, 240.0, 260.0, 80.0, 80.0, 80.0)
NAMES = ("outer_yaw", "outer_pitch", "outer_insertion", "outer_roll", "outer_wrist_pitch",
         "outer_wrist_yaw", "jaw")
SAMPLES = 100


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, z: float) -> np.ndarray:
    out = np.eye(4)
    out[0, 3], out[2, 3] = x, z
    return out


def dh_tool_tip(q: np.ndarray) -> np.ndarray:
    """4x4 base_T_tooltip: Craig's modified DH, Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d)
    per row (q added to theta or d, with the offset), then the tooltip offset."""
    transform = np.eye(4)
    for (alpha, a, theta, d, prismatic, offset), qi in zip(DVRK_DH, q[:6], strict=True):
        if prismatic:
            d = d + qi + offset
        else:
            theta = theta + qi + offset
        transform = transform @ _rot_x(alpha) @ _trans(a, 0.0) @ _rot_z(theta) @ _trans(0.0, d)
    return transform @ DVRK_TOOLTIP_OFFSET


def _limits() -> tuple[np.ndarray, np.ndarray]:
    low = np.radians(DVRK_LOWER)
    high = np.radians(DVRK_UPPER)
    low[2], high[2] = DVRK_LOWER[2] * 1e-3, DVRK_UPPER[2] * 1e-3
    return low, high


@pytest.fixture(scope="module")
def psm_model() -> mujoco.MjModel:
    return psm.build_psm_spec().compile()


@pytest.fixture(scope="module")
def random_q() -> np.ndarray:
    low, high = _limits()
    return np.random.default_rng(25).uniform(low, high, size=(SAMPLES, 7))


def _qpos(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    qpos = np.zeros(model.nq)
    for name, value in zip(NAMES, q, strict=True):
        qpos[model.jnt_qposadr[model.joint(name).id]] = value
    return qpos


def test_joint_names_and_limits_are_the_dvrk_s(psm_model):
    low, high = _limits()
    for index, name in enumerate(NAMES):
        joint = psm_model.joint(name)
        np.testing.assert_allclose(psm_model.jnt_range[joint.id], [low[index], high[index]],
                                   rtol=0, atol=1e-15)
    assert psm_model.jnt_type[psm_model.joint("outer_insertion").id] == mujoco.mjtJoint.mjJNT_SLIDE
    assert {psm_model.site(i).name for i in range(psm_model.nsite)} >= {"rcm", "tool_tip"}


def test_tool_tip_matches_the_published_dh_table(psm_model, random_q):
    """MuJoCo's FK of the tool_tip site (position and axes, in the RCM frame = world here)
    equals the dVRK's DH table at 100 random joint vectors within the limits."""
    data = mujoco.MjData(psm_model)
    site = psm_model.site("tool_tip").id
    rcm = psm_model.site("rcm").id
    worst_position = worst_rotation = 0.0
    for q in random_q:
        data.qpos[:] = _qpos(psm_model, q)
        mujoco.mj_kinematics(psm_model, data)
        expected = dh_tool_tip(q)
        position = data.site_xpos[site] - data.site_xpos[rcm]
        worst_position = max(worst_position, float(np.linalg.norm(position - expected[:3, 3])))
        rotation = data.site_xmat[site].reshape(3, 3)
        worst_rotation = max(worst_rotation, float(np.abs(rotation - expected[:3, :3]).max()))
    assert worst_position < 1e-9
    assert worst_rotation < 1e-9


def test_shaft_axis_passes_through_the_rcm(psm_model, random_q):
    """The axis of every shaft capsule, as built and posed by MuJoCo, passes through the
    rcm site (distance < 1e-9 m) at the same 100 joint vectors, and the wrist pitch axis
    (DH frame 4) is on it at outer_insertion - 15.6 mm from the RCM."""
    data = mujoco.MjData(psm_model)
    rcm = psm_model.site("rcm").id
    shafts = [g for g in range(psm_model.ngeom) if psm_model.geom(g).name.startswith("shaft_")]
    assert len(shafts) == psm.SHAFT_SEGMENTS
    roll_link = psm_model.body("outer_roll_link").id
    worst = 0.0
    for q in random_q:
        data.qpos[:] = _qpos(psm_model, q)
        mujoco.mj_kinematics(psm_model, data)
        port = data.site_xpos[rcm]
        for geom in shafts:
            axis = data.geom_xmat[geom].reshape(3, 3)[:, 2]
            offset = port - data.geom_xpos[geom]
            worst = max(worst, float(np.linalg.norm(offset - (offset @ axis) * axis)))
        wrist = data.xpos[roll_link] - port
        assert np.linalg.norm(wrist) == pytest.approx(abs(q[2] - 0.0156), abs=1e-9)
    assert worst < 1e-9


def test_prefix_names_every_joint_and_the_port(psm_model):
    model = psm.build_psm_spec(prefix="psm1_").compile()
    joints = {model.joint(j).name for j in range(model.njnt)}
    assert joints == {f"psm1_{name}" for name in NAMES}
    assert model.site("psm1_rcm").id >= 0 and model.site("psm1_tool_tip").id >= 0
    assert model.nu == 7


def test_rcm_rotation_points_the_shaft_along_the_nominal_direction():
    direction = np.array([0.0, -0.5, 1.0])
    tissue_R_rcm = psm.rcm_rotation_in_tissue(direction)
    np.testing.assert_allclose(tissue_R_rcm.T @ tissue_R_rcm, np.eye(3), atol=1e-12)
    assert np.linalg.det(tissue_R_rcm) == pytest.approx(1.0)
    # at q = 0 the tool (frame 4) points along -z_0
    shaft = dh_tool_tip(np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0]))[:3, 3]
    np.testing.assert_allclose(tissue_R_rcm @ shaft / np.linalg.norm(shaft),
                               direction / np.linalg.norm(direction), atol=1e-4)


# share/pid/sawControllersPID-PSM.json (commit 67fe13fc53f9bcfccbaec8897df772a788db186a):
# "p_gain", "d_gain" per joint, SI units
DVRK_P_GAIN = (200.0, 200.0, 8000.0, 6.0, 6.0, 6.0, 6.0)
DVRK_D_GAIN = (12.0, 8.0, 300.0, 0.09, 0.09, 0.09, 0.09)
DVRK_EFFORT = (4.97, 4.97, 14.81, 0.33, 0.25, 0.20, 0.16)  # "tool-torque-limit"


def test_servos_are_the_dvrk_pid_within_its_effort_limits(psm_model):
    """Each joint's position actuator is tau = p (u - q) - d qdot with the dVRK's PID gains,
    its force clamped to the dVRK's torque limit."""
    for index, name in enumerate(NAMES):
        actuator = psm_model.actuator(f"{name}_servo")
        assert psm_model.actuator_trnid[actuator.id, 0] == psm_model.joint(name).id
        assert actuator.gainprm[0] == pytest.approx(DVRK_P_GAIN[index], rel=1e-12)
        assert actuator.biasprm[1] == pytest.approx(-DVRK_P_GAIN[index], rel=1e-12)
        assert actuator.biasprm[2] == pytest.approx(-DVRK_D_GAIN[index], rel=1e-12)
        np.testing.assert_allclose(actuator.forcerange,
                                   [-DVRK_EFFORT[index], DVRK_EFFORT[index]], rtol=1e-12)
