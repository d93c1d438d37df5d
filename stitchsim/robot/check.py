"""One call from a scenario, or from a stored result of it, to a robot feasibility verdict.

``check_plan`` simulates the scenario under a named plan (``run_plan``) and checks it on
the robot of its ``[robot]`` table; ``check_stored`` checks a result stored earlier: a
``run --json`` / ``plan-stitch --json`` file (the needle and grasp poses per step) or a
``--save-result`` archive (the whole insertion), refused where it is another scenario's.
Both return a ``RobotCheck``: the report, the joint trajectory, the scene it was made in,
and which plan and exit error it was.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stitchsim.errors import InputError
from stitchsim.robot.config import RobotConfig
from stitchsim.robot.feasibility import FeasibilityReport
from stitchsim.robot.scene import RobotScene
from stitchsim.robot.trajectory import JointTrajectory
from stitchsim.scenario import Scenario


@dataclass(frozen=True)
class RobotCheck:
    """A feasibility check and what it checked.

    Attributes:
        report: the verdict, per waypoint and per arm.
        trajectory: the joint trajectory (rad, m for prismatic joints; per waypoint).
        scene: the MuJoCo scene the check was made in.
        scenario_name: the scenario of the checked stitch.
        plan: the plan's name (``"stored"`` for a stored pose list without one).
        exit_error_mm: the checked stitch's exit error (mm), None where not stored.
    """

    report: FeasibilityReport
    trajectory: JointTrajectory
    scene: RobotScene
    scenario_name: str
    plan: str
    exit_error_mm: float | None


def _stored_poses(source: str | Path) -> dict[str, Any] | None:
    """The JSON of a ``run --json`` file; None for an .npz archive or a plan-stitch file
    (whose ``result_file`` ``load_result`` reads)."""
    path = Path(source)
    if not path.is_file() or zipfile.is_zipfile(path):
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{source}: not a stitchsim result ({exc.__class__.__name__})"
                         ) from None
    if isinstance(data, dict) and "result_file" in data:
        return None
    return data


def _check_result(result, config: RobotConfig) -> RobotCheck:
    """Check a simulated insertion (``InsertionResult``) on the robot of ``config``."""
    from stitchsim.robot.feasibility import check_result_feasibility, result_scene

    scene = result_scene(result, config)
    report, trajectory = check_result_feasibility(result, scene=scene)
    return RobotCheck(report, trajectory, scene, result.scenario.name, result.plan,
                      result.exit_error_mm)


def check_stored(scenario: Scenario, source: str | Path,
                 config: RobotConfig | None = None) -> RobotCheck:
    """Check a stored result of ``scenario`` on the robot.

    Args:
        scenario: the scenario the result was made of (its needle, tissue block and
            physics; the physics are compared with an archive's).
        source: a ``run --json`` / ``plan-stitch --json`` file (the needle and grasp poses
            per step) or a ``--save-result`` .npz archive (the whole insertion).
        config: the robot to check on (None: the scenario's ``[robot]``, else the default
            ``RobotConfig``).

    Returns:
        The ``RobotCheck``; its plan is the file's ``plan`` (``"stored"`` where a pose file
        names none), its exit error the stored one (mm, None where not stored).

    Raises:
        InputError: the file is no stitchsim result, is damaged, or is another scenario's.
    """
    from stitchsim.results import load_result
    from stitchsim.robot.feasibility import check_feasibility, feasibility_scene
    from stitchsim.robot.needle_model import NeedleGeometry
    from stitchsim.robot.scene_common import TissueBlock
    from stitchsim.robot.stitch import stitch_from_result_dict
    from stitchsim.scenario import physics_difference

    config = config or scenario.robot or RobotConfig()
    data = _stored_poses(source)
    if data is not None:
        stitch = stitch_from_result_dict(data, scenario, str(source), executed=True)
        block = TissueBlock.of(scenario.tissue)
        scene = feasibility_scene(stitch, block, config, NeedleGeometry.of(scenario.needle))
        report, trajectory = check_feasibility(stitch, block, config, scene=scene)
        plan = data.get("plan") if isinstance(data.get("plan"), str) else "stored"
        return RobotCheck(report, trajectory, scene, scenario.name, plan,
                          data.get("exit_error_mm"))
    result = load_result(source)
    differs = physics_difference(result.scenario, scenario)
    if differs is not None:
        raise InputError(f"{source}: a result of scenario {result.scenario.name!r} "
                         f"({result.scenario.source}), not of {scenario.source}: {differs}")
    return _check_result(result, config)


def check_plan(scenario: Scenario, plan: str = "none", config: RobotConfig | None = None,
               true_tissue: Scenario | None = None, noise_mm: float = 0.0,
               progress: Callable[..., None] | None = None) -> RobotCheck:
    """Simulate ``scenario`` under ``plan`` and check it on the robot.

    The simulation is ``stitchsim.planning.runner.run_plan``. The arm placement and the
    arm file are checked before the insertion (an ``InputError`` then, not after a
    simulation).

    Args:
        scenario: the nominal model (the plan is computed on it).
        plan: a ``run_plan`` plan name: "none", "open-loop", "iterative", "closed-loop".
        config: the robot to check on (None: the scenario's ``[robot]``, else the default
            ``RobotConfig``).
        true_tissue: the tissue the plan is executed on (None: ``scenario``).
        noise_mm: closed loop: standard deviation of the exit-marker measurement, mm.
        progress: passed to ``run_plan``, called as ``progress(done, total, label)``.

    Returns:
        The ``RobotCheck`` of the simulated insertion.

    Raises:
        InputError: a bad arm placement or arm file, an unknown plan or a bad number.
        ConvergenceError: the insertion or the planner found no equilibrium.
    """
    from stitchsim.planning.runner import run_plan
    from stitchsim.robot.scene import check_scenario_scene

    config = config or scenario.robot or RobotConfig()
    check_scenario_scene(scenario, config, with_grasper=scenario.grasp is not None)
    result = run_plan(scenario, plan, progress=progress, true_tissue=true_tissue,
                      noise_mm=noise_mm)
    return _check_result(result, config)
