"""Feasibility verdicts: a good stitch passes, each kind of bad placement or speed is named."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from stitchsim.robot.config import RobotConfig
from stitchsim.robot.feasibility import (
    REASONS,
    FeasibilityThresholds,
    check_feasibility,
    check_trajectory,
    feasibility_from_arrays,
    feasibility_report_lines,
)
from stitchsim.robot.ik import solve_stitch_ik
from stitchsim.robot.needle_model import NeedleGeometry
from stitchsim.robot.replay import replay_trajectory
from stitchsim.robot.scene import build_scene
from stitchsim.robot.scene_common import TissueBlock
from stitchsim.robot.stitch import synthetic_stitch


@pytest.mark.parametrize("height_mm", [30.0, 100.0])
def test_default_stitch_is_feasible(height_mm: float) -> None:
    stitch = synthetic_stitch(height_mm, with_loads=True)
    report, trajectory = check_feasibility(stitch, TissueBlock(100.0, height_mm, 40.0))
    assert report.verdict == "feasible", report.detail
    assert report.first_failing_waypoint is None and report.reason is None
    assert len(report.waypoints) == len(trajectory) >= 100
    assert min(report.summary["min_joint_margin_rad"].values()) > 0.5
    assert report.summary["min_distance_m"] > 0.005
    json.dumps(report.to_dict())
    lines = feasibility_report_lines(report)
    assert lines[0] == "robot feasibility: FEASIBLE"


def test_counter_clockwise_and_moving_centre_are_feasible() -> None:
    stitch = synthetic_stitch(60.0, direction=1, centre_shift_mm=(-3.0, -1.5))
    report = feasibility_from_arrays(
        stitch.theta_rad, stitch.centre_mm, (100.0, 60.0, 40.0), RobotConfig()
    )
    assert report.verdict == "feasible", report.detail


def test_tissue_out_of_reach_is_unreachable() -> None:
    config = RobotConfig(base_offset_mm=(-550.0, -300.0, -1500.0))  # tissue 1.5 m away
    report, _ = check_feasibility(synthetic_stitch(100.0), TissueBlock(), config)
    assert report.verdict == "infeasible"
    assert report.reason == "unreachable"
    assert report.first_failing_waypoint == 0
    assert report.waypoints[0].failures[0] == "unreachable"
    assert "waypoint 0" in feasibility_report_lines(report)[1]


def test_wrist_roll_beyond_joint7_range_is_joint_limit() -> None:
    # Base on the clamp side, 0.7 m below the table top, yawed -15 deg: the elbow posture
    # leaves joint 7 (the roll of the driver) too little range for the needle's pi turn.
    config = RobotConfig(base_offset_mm=(200.0, -700.0, -700.0), base_yaw_deg=-15.0)
    report, trajectory = check_feasibility(synthetic_stitch(100.0), TissueBlock(), config)
    assert report.reason == "joint_limit"
    first = report.first_failing_waypoint
    assert first is not None and first > len(trajectory) // 2  # late in the stitch
    assert "joint7" in report.detail
    assert report.waypoints[first].failures[0] == "joint_limit"
    assert f"waypoint {first}" in feasibility_report_lines(report)[1]
    assert all(not w.failures for w in report.waypoints[:first])


def test_base_turned_away_is_joint_limit() -> None:
    # Yaw is absorbed by joint 1 until its range runs out: turned 175 deg from the default
    # the arm cannot face the block with joint 1 in range.
    config = RobotConfig(base_yaw_deg=-123.0)
    report, _ = check_feasibility(synthetic_stitch(100.0), TissueBlock(), config)
    assert report.reason == "joint_limit"
    assert report.first_failing_waypoint == 0
    assert "would need" in report.detail


def test_hundred_times_faster_is_velocity() -> None:
    config = RobotConfig(step_time_s=0.001)
    report, _ = check_feasibility(synthetic_stitch(100.0), TissueBlock(), config)
    assert report.reason == "velocity"
    assert report.first_failing_waypoint == 1
    assert "joint7" in report.detail and "rad/s" in report.detail
    assert report.waypoints[1].velocity_ratio > 10.0


def test_ct1_needle_is_checked_as_itself() -> None:
    # The check builds the stitch's needle: the trajectory's tip sites are R_CT1 from the
    # centre, where the stitch puts the CT-1 tip, not where an SH tip would be.
    radius_mm = 36.0 / np.pi
    needle = NeedleGeometry(radius_mm=radius_mm, wire_diameter_mm=0.97)
    stitch = synthetic_stitch(100.0, radius_mm=radius_mm)
    report, trajectory = check_feasibility(stitch, TissueBlock(), needle=needle)
    assert report.verdict == "feasible", report.detail
    frame = build_scene(needle=needle).frame
    tips_mm = trajectory.centre_mm + radius_mm * np.column_stack(
        [np.cos(trajectory.theta_rad), np.sin(trajectory.theta_rad)])
    tip_error = np.linalg.norm(trajectory.needle_tip_world_m - frame.points_to_world(tips_mm),
                               axis=1)
    assert tip_error.max() < 2e-5  # the IK tolerance (0.01 mm, 0.1 mrad x R)
    np.testing.assert_allclose(
        np.linalg.norm(trajectory.needle_tip_world_m - trajectory.needle_centre_world_m, axis=1),
        radius_mm * 1e-3, atol=1e-12)
    with pytest.raises(ValueError, match="radius"):
        check_feasibility(synthetic_stitch(100.0), TissueBlock(), needle=needle)


@pytest.fixture(scope="module")
def default_run():
    scene = build_scene(TissueBlock(100.0, 30.0, 40.0))
    stitch = synthetic_stitch(30.0, with_loads=True)
    trajectory = solve_stitch_ik(scene, stitch)
    return scene, trajectory, replay_trajectory(scene, trajectory, stitch)


# (threshold field, measured WaypointCheck field, the check fails when measured < threshold
# ("min") or > threshold ("max"), reason)
THRESHOLD_CHECKS = [
    ("min_joint_margin_rad", "joint_margin_rad", "min", "joint_limit"),
    ("min_clearance_m", "min_distance_m", "min", "collision"),
    ("min_singular_value_m", "min_singular_value_m", "min", "singular"),
    ("max_velocity_ratio", "velocity_ratio", "max", "velocity"),
    ("max_torque_ratio", "torque_ratio", "max", "force"),
]


@pytest.fixture(scope="module")
def measured(default_run):
    """The default run's report (feasible) and each measured quantity per waypoint."""
    scene, trajectory, replay = default_run
    report = check_trajectory(scene, trajectory, replay)
    assert report.feasible, report.detail
    values = {field: np.array([getattr(w, field) for w in report.waypoints])
              for _, field, _, _ in THRESHOLD_CHECKS}
    return report, values


def _check(default_run, **thresholds):
    scene, trajectory, replay = default_run
    return check_trajectory(scene, trajectory, replay,
                            thresholds=dataclasses.replace(FeasibilityThresholds(), **thresholds))


def _fails(values: np.ndarray, threshold: float, sense: str) -> np.ndarray:
    return values < threshold if sense == "min" else values > threshold


@pytest.mark.parametrize(("threshold", "field", "sense", "reason"), THRESHOLD_CHECKS,
                         ids=[c[3] for c in THRESHOLD_CHECKS])
def test_each_threshold_fails_exactly_where_its_quantity_crosses_it(
    default_run, measured, threshold: str, field: str, sense: str, reason: str
) -> None:
    _, values = measured
    values = values[field]
    assert values.min() < values.max()
    # A threshold between two measured values, half way along their sorted list.
    ordered = np.sort(values)
    middle = 0.5 * (ordered[len(ordered) // 2 - 1] + ordered[len(ordered) // 2])
    expected = _fails(values, middle, sense)
    assert 0 < expected.sum() < len(values)
    report = _check(default_run, **{threshold: middle})
    assert report.verdict == "infeasible" and report.reason == reason
    assert report.first_failing_waypoint == int(np.argmax(expected))
    np.testing.assert_array_equal([reason in w.failures for w in report.waypoints], expected)
    assert all(w.failures in ((), (reason,)) for w in report.waypoints)
    assert reason in REASONS
    # At the extreme the check still passes; a hair beyond it, only the extreme waypoint fails.
    extreme = values.min() if sense == "min" else values.max()
    assert _check(default_run, **{threshold: extreme}).verdict == "feasible"
    beyond = np.nextafter(extreme, np.inf if sense == "min" else -np.inf)
    report = _check(default_run, **{threshold: beyond})
    worst = int(np.argmin(values) if sense == "min" else np.argmax(values))
    assert report.first_failing_waypoint == worst and report.reason == reason
    assert [w.index for w in report.waypoints if w.failures] == list(
        np.flatnonzero(values == extreme))


def _records(values: np.ndarray, sense: str) -> set[int]:
    """Waypoints k > 0 whose value is beyond every earlier one (so a threshold there makes
    k the first failure)."""
    if sense == "min":
        return {k for k in range(1, len(values)) if values[k] < values[:k].min()}
    return {k for k in range(1, len(values)) if values[k] > values[:k].max()}


def test_reason_precedence_at_a_waypoint(default_run, measured) -> None:
    _, values = measured
    sigma, torque = values["min_singular_value_m"], values["torque_ratio"]
    both = sorted(_records(sigma, "min") & _records(torque, "max"))
    assert both, "no waypoint where sigma_min and the torque both reach a new extreme"
    k = both[len(both) // 2]
    # Thresholds a hair inside waypoint k's values: both checks fail first at k.
    report = _check(default_run, min_singular_value_m=np.nextafter(sigma[k], np.inf),
                    max_torque_ratio=np.nextafter(torque[k], -np.inf))
    assert report.first_failing_waypoint == k
    assert report.waypoints[k].failures == ("singular", "force")
    assert report.reason == "singular"  # the earlier of the two in REASONS
    assert all(not w.failures for w in report.waypoints[:k])
    assert np.isfinite(report.summary["min_manipulability"])


def test_first_failing_waypoint_wins_over_precedence(default_run, measured) -> None:
    _, values = measured
    sigma, torque = values["min_singular_value_m"], values["torque_ratio"]
    late = max(_records(sigma, "min"))
    early = min(k for k in _records(torque, "max") if k < late and sigma[k] > sigma[late])
    report = _check(default_run, min_singular_value_m=np.nextafter(sigma[late], np.inf),
                    max_torque_ratio=np.nextafter(torque[early], -np.inf))
    # force (later in REASONS) fails first, singular only further on.
    assert report.first_failing_waypoint == early and report.reason == "force"
    assert report.waypoints[early].failures == ("force",)
    assert "singular" in report.waypoints[late].failures
