"""The sweep's worker function: one variant in, one result row out (runs in any process).

``run_variant`` is what the local process pool and Dask workers call. It takes one plain
dict (picklable, small: the variant's scenario as a dict, not a Scenario), rebuilds and
runs the scenario, and returns a plain dict of result columns. It never raises for a
failing variant: a ``ConvergenceError`` or any other exception becomes a row with
``status = "failed"`` and the error message, so one bad variant cannot stop a sweep.
``end_reason`` says what ended the insertion (one of ``END_REASONS``: the result's, or the
physical end / numerical failure that raised; empty for any other error).
"""

from __future__ import annotations

import time
from typing import Any

from stitchsim.errors import ConvergenceError, outcome_of
from stitchsim.planning.runner import run_plan
from stitchsim.scenario import scenario_from_dict

#: Result columns the worker fills (None where not applicable), in CSV order.
RESULT_COLUMNS = ("status", "end_reason", "exit_error_mm", "exit_error_deformed_mm",
                  "underbite_mm", "n_steps", "newton_iterations", "wall_time_s", "task_time_s")
#: Extra columns when the spec asks for the robot check.
FEASIBILITY_COLUMNS = ("feasibility", "feasibility_reason", "first_failing_waypoint")


def make_task(variant_id: str, scenario: dict[str, Any], planner: str, feasibility: bool,
              source: str) -> dict[str, Any]:
    """The picklable argument of ``run_variant``.

    Args:
        variant_id: the variant's id (``spec.variant_id``).
        scenario: the variant's scenario as a dict (``Scenario.to_dict()``).
        planner: the plan name (``PLANS``).
        feasibility: also run the robot feasibility check.
        source: the spec file, named in the scenario's messages.

    Returns:
        A plain dict of those five entries.
    """
    return {"variant_id": variant_id, "scenario": scenario, "planner": planner,
            "feasibility": feasibility, "source": source}


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_variant(task: dict[str, Any]) -> dict[str, Any]:
    """Run one variant; return its result columns (``RESULT_COLUMNS``, the feasibility
    columns when asked, ``error`` and ``variant_id``).

    ``wall_time_s`` is the insertion's own time (``InsertionResult.wall_time_s``, s);
    ``task_time_s`` is this whole call: rebuilding the scenario, building the tissue model,
    the insertion(s) and the robot check (s).

    Args:
        task: a ``make_task`` dict.

    Returns:
        The row: ``variant_id``, ``status`` ("ok" or "failed"), ``error`` ("" or one line),
        the ``RESULT_COLUMNS`` (errors mm, times s; None where not run) and with
        feasibility the ``FEASIBILITY_COLUMNS``. A failing variant is a row, never an
        exception.
    """
    start = time.perf_counter()
    row: dict[str, Any] = {key: None for key in RESULT_COLUMNS}
    if task["feasibility"]:
        row.update({key: None for key in FEASIBILITY_COLUMNS})
    row.update(variant_id=task["variant_id"], status="failed", error="")
    stage = ""
    try:
        scenario = scenario_from_dict(task["scenario"], task["source"])
        result = run_plan(scenario, task["planner"])
        row.update(end_reason=result.end_reason, exit_error_mm=float(result.exit_error_mm),
                   exit_error_deformed_mm=float(result.exit_error_deformed_mm),
                   underbite_mm=float(result.underbite_mm), n_steps=len(result.steps),
                   newton_iterations=int(sum(s.newton_iterations for s in result.steps)),
                   wall_time_s=float(result.wall_time_s))
        if task["feasibility"]:
            stage = "robot check: "
            row.update(_feasibility(scenario, result))
        row["status"] = "ok"
    except Exception as exc:  # a failing variant is a row, not a crashed sweep
        row["error"] = stage + _one_line(exc)
        if isinstance(exc, ConvergenceError) and not stage:
            row["end_reason"] = outcome_of(exc)
    row["task_time_s"] = time.perf_counter() - start
    return row


def _feasibility(scenario, result) -> dict[str, Any]:
    """Robot check of the stitch (mink IK + MuJoCo replay): verdict, reason, waypoint."""
    from stitchsim.robot.config import RobotConfig
    from stitchsim.robot.feasibility import check_result_feasibility

    report, _ = check_result_feasibility(result, scenario.robot or RobotConfig())
    return {"feasibility": report.verdict, "feasibility_reason": report.reason or "",
            "first_failing_waypoint": report.first_failing_waypoint}
