"""Run a scenario under a named plan: the one entry point the CLI, renderer and studies share.

Plans:

* ``none``: the needle turns about a fixed centre (the paper's unplanned insertion).
* ``open-loop``: the paper's Algorithm 2 (our convergent "aim" form, ``planning``) computed
  on the scenario's (nominal) model; on a different true tissue the plan's needle poses
  (centre and needle angle per step) are executed unchanged, as in the paper's
  experiments.
* ``iterative``: shooting on the nominal model (re-simulations until the exit error is
  below ``tol_mm``), then replayed on the true tissue if one is given.
* ``closed-loop``: the centre is servoed on the true tissue's measured displacement of the
  desired exit point (optionally noisy); with no true tissue given, true = nominal.

``true_tissue``: the tissue that is actually cut (another Scenario with its own material,
friction, cutting force and thickness); None means the nominal model is exact.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable

from stitchsim.config import check_choice, check_number
from stitchsim.errors import InputError
from stitchsim.insertion import InsertionResult, PlanReport, execute, simulate
from stitchsim.planning.names import ITERATIVE_TOL_MM, PLAN_TOL_MM, PLANS
from stitchsim.planning.planners import ClosedLoopPlanner, OpenLoopPlanner, iterative_plan
from stitchsim.scenario import Scenario

#: --perturb names -> scenario fields (relative changes of the true tissue)
PERTURBABLE = {
    "lam": "tissue.lam_MPa",
    "mu": "tissue.mu_MPa",
    "friction": "needle.friction_N_per_mm",
    "cutting": "needle.cutting_force_N",
    "thickness": "tissue.thickness_mm",
}


def parse_perturbation(text: str) -> dict[str, float]:
    """``"lam=+0.3,mu=-0.2"`` -> {"lam": 0.3, "mu": -0.2} (relative changes, > -1).

    Args:
        text: comma-separated ``NAME=CHANGE`` items, NAME one of ``PERTURBABLE``, CHANGE a
            relative change (dimensionless; +0.3 is 30 % more).

    Returns:
        The relative change by name, dimensionless.

    Raises:
        InputError: the text is empty or unreadable, a name is unknown or given twice, or
            a change is <= -1 (it would make the parameter non-positive).
    """
    out: dict[str, float] = {}
    if not text or not text.strip():
        raise InputError("parse_perturbation", "text", "empty (expected e.g. lam=+0.3,mu=-0.2)")
    for item in text.split(","):
        m = re.fullmatch(r"\s*([A-Za-z_]+)\s*=\s*([-+]?\d*\.?\d+(?:[eE][-+]?\d+)?)\s*", item)
        if not m:
            raise InputError("parse_perturbation", "text",
                             f"cannot read {item!r} (expected NAME=+0.3)")
        name, value = m.group(1), float(m.group(2))
        if name not in PERTURBABLE:
            raise InputError("parse_perturbation", "text", f"unknown parameter {name!r} "
                             f"(choose from {', '.join(PERTURBABLE)})")
        if name in out:
            raise InputError("parse_perturbation", "text", f"{name} given twice")
        if not value > -1.0:
            raise InputError("parse_perturbation", "text",
                             f"{name}={value:+g} would make it non-positive")
        out[name] = value
    return out


def perturbed(scenario: Scenario, changes: dict[str, float], name: str | None = None
              ) -> Scenario:
    """The true tissue: ``scenario`` with parameters scaled by (1 + change).

    Args:
        scenario: the nominal model.
        changes: relative change by ``PERTURBABLE`` name (``parse_perturbation``),
            dimensionless.
        name: the new scenario's name; None: the nominal name with the changes appended.

    Returns:
        The perturbed ``Scenario``.
    """
    values = {}
    for key, change in changes.items():
        dotted = PERTURBABLE[key]
        section, field = dotted.split(".")
        values[dotted] = getattr(getattr(scenario, section), field) * (1.0 + change)
    out = scenario.with_values(**values)
    label = name or scenario.name + "+" + ",".join(f"{k}{v:+.3g}" for k, v in changes.items())
    return dataclasses.replace(out, name=label)


def run_plan(scenario: Scenario, plan: str = "none",
             progress: Callable[[int, int, str], None] | None = None,
             true_tissue: Scenario | None = None, noise_mm: float = 0.0,
             iterative_tol_mm: float = ITERATIVE_TOL_MM, iterative_max_runs: int = 4,
             log: Callable[[str], None] | None = None,
             plan_tol_mm: float = PLAN_TOL_MM) -> InsertionResult:
    """Simulate ``scenario`` under a named plan (see the module docstring).

    Planned results carry a ``PlanReport`` (``result.report``): whether the plan met its
    tolerance. ``plan_failure_message`` words a miss.

    Args:
        scenario: the nominal model (the plan is computed on it).
        plan: one of ``PLANS``: "none", "open-loop", "iterative", "closed-loop".
        progress: called as ``progress(done, total, label)`` after each step.
        true_tissue: the tissue the plan is executed on (None: the nominal one).
        noise_mm: closed loop: standard deviation of the exit-marker measurement (mm).
        iterative_tol_mm: iterative: exit error to reach on the nominal model (mm).
        iterative_max_runs: iterative: most re-simulations.
        log: called with one line per iterative run.
        plan_tol_mm: the tolerance on the exit error of the model the plan was computed
            (open-loop) or servoed (closed-loop) on (mm).

    Returns:
        The ``InsertionResult`` of the executed plan.

    Raises:
        InputError: an unknown plan or a bad number (naming the parameter).
        InsertionEnded: the needle left the tissue or did not reach the exit.
        ConvergenceError: the insertion or the planner found no equilibrium.
    """
    check_choice(plan, "run_plan", "plan", PLANS)
    check_number(noise_mm, "run_plan", "noise_mm", ge=0)
    check_number(plan_tol_mm, "run_plan", "plan_tol_mm", gt=0)
    check_number(iterative_tol_mm, "run_plan", "iterative_tol_mm", gt=0)
    check_number(iterative_max_runs, "run_plan", "iterative_max_runs", integer=True, ge=1)
    true = true_tissue or scenario
    if plan == "none":
        return simulate(true, progress=progress)
    if plan == "closed-loop":
        result = _mark_convergence(simulate(true, ClosedLoopPlanner(noise_mm=noise_mm),
                                            progress=progress), plan_tol_mm)
    else:
        if plan == "open-loop":
            nominal = _mark_convergence(simulate(scenario, OpenLoopPlanner(),
                                                 progress=progress), plan_tol_mm)
        else:
            nominal = _mark_convergence(iterative_plan(
                scenario, tol_mm=iterative_tol_mm, max_runs=iterative_max_runs,
                progress=progress, log=log), iterative_tol_mm)
        if true_tissue is None:
            result = nominal
        else:
            # the robot executes the plan's needle poses on the true tissue
            result = dataclasses.replace(
                execute(nominal.path, true, progress=progress, name=plan),
                report=dataclasses.replace(nominal.report,
                                           nominal_exit_error_mm=nominal.exit_error_mm))
    result = dataclasses.replace(result, plan=plan)
    if true_tissue is not None:
        result = dataclasses.replace(result, report=dataclasses.replace(
            result.report, true_tissue=true_tissue.to_dict(), nominal_scenario=scenario.name))
    return result


def _mark_convergence(result: InsertionResult, tol_mm: float) -> InsertionResult:
    """``result``, the run on the model the plan was made on, marked converged or not."""
    report = result.report or PlanReport(plan=result.plan)
    met = result.exit_error_mm <= tol_mm and result.force_limit_exceeded is None
    return dataclasses.replace(result, report=dataclasses.replace(
        report, converged=bool(met), tol_mm=tol_mm, error_mm=result.exit_error_mm))


def plan_failure_message(result: InsertionResult) -> str | None:
    """One line saying how a plan missed its tolerance or the grasp force limit (any run
    with a grasp, planned or not), or None if it met them (or no plan).

    Args:
        result: a ``run_plan`` result.

    Returns:
        The line (errors in mm), or None.
    """
    over = result.force_limit_exceeded
    if over is not None:
        return (f"{result.plan} run with the grasp at {result.scenario.grasp.position_mm:g} mm "
                f"does not meet its limits: {over} (exit error {result.exit_error_mm:.4f} mm)")
    r = result.report
    if r is None or r.converged is None or r.converged:
        return None
    name = result.plan
    model = "the nominal model" if name in ("open-loop", "iterative") else "the tissue"
    text = (f"{name} plan did not converge: exit error {r.error_mm:.4f} mm "
            f"on {model} > tolerance {r.tol_mm:g} mm after {len(result.steps)} steps")
    if r.iterative_errors_mm is not None:
        text += f" and {len(r.iterative_errors_mm)} runs"
    if r.iterative_stopped:
        text += f"; stopped: {r.iterative_stopped}"
    if r.aim_miss_last_mm is not None:
        text += (f"; at the last step the needle circle still missed the desired exit point by "
                 f"{r.aim_miss_last_mm:.3f} mm (most: {r.aim_miss_max_mm:.3f} mm at step "
                 f"{r.aim_miss_max_step})")
    return text
