"""The whole-stitch optimiser and the plans built on it: a plan over the grasp force limit
is never met, the start is not labelled optimised, results are never changed in place, and
only the trial-invalid exceptions count as invalid trials."""

import dataclasses

import numpy as np
import pytest

import stitchsim.planning.stitch_optimiser as so
from stitchsim.errors import ConvergenceError
from stitchsim.insertion import simulate
from stitchsim.planning.plan_stitch import StitchPlan, _optimised, grasp_outcome
from stitchsim.planning.planners import OpenLoopPlanner
from stitchsim.scenario import GraspSpec, scenario_from_dict


def small_block():
    return scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0,
                                          "thickness_mm": 10.0, "needle_spacing_mm": 1.25},
                               "needle": {"step_rad": 0.16}}, "small")


@pytest.fixture(scope="module")
def over_limit():
    """A grasp plan of the small block within the tolerance but over its force limit."""
    sc = small_block()
    spec = GraspSpec(position_mm=float(sc.desired_exit_mm[0]) - 3.0, force_limit_N=1e-6)
    outcome = grasp_outcome(sc, spec, tol_mm=0.05)
    assert outcome.exit_error_mm is not None and outcome.exit_error_mm <= 0.05
    assert outcome.grasp_force_N > spec.force_limit_N
    return dataclasses.replace(sc, grasp=spec), outcome


def test_a_plan_over_the_force_limit_is_not_met_and_says_so(over_limit):
    sc, outcome = over_limit
    assert not outcome.meets_tolerance
    assert "force limit 1e-06 N" in outcome.line()
    plan = StitchPlan(sc, 0.05, outcome, [outcome])
    assert not plan.met and "force limit 1e-06 N" in plan.reason


def test_the_optimiser_does_not_stop_at_a_start_over_the_force_limit(over_limit):
    sc, outcome = over_limit
    base = outcome.result
    report_before = base.report
    opt = so.optimise_stitch(sc, base, tol_mm=0.05, max_insertions=0)
    # the start is within the tolerance, but not valid: it is not the answer
    assert opt.invalid is not None and "force limit" in opt.invalid
    assert not opt.improved and opt.best.report.converged is False
    assert "budget" in opt.stopped
    # nothing was changed in place
    assert base.report is report_before
    assert opt.best is not base
    chosen = _optimised(sc, outcome, "grasp, optimised centre and pull", 0.05, 0, True, None)
    assert not chosen.meets_tolerance
    assert "optimised" not in chosen.strategy.split("(")[0]
    assert "found no better valid plan in 0 insertions" in chosen.strategy
    assert "force limit" in chosen.line()


def test_a_start_within_the_tolerance_is_kept_unchanged_and_not_called_optimised():
    sc = small_block()
    base = simulate(sc, OpenLoopPlanner())
    assert base.exit_error_mm <= 0.05
    before = dataclasses.asdict(base.report) if base.report else None
    opt = so.optimise_stitch(sc, base, tol_mm=0.05, max_insertions=4)
    assert opt.insertions == 0 and not opt.improved and opt.invalid is None
    assert opt.best.plan == base.plan != "optimised"
    assert opt.best.report.converged is True
    assert (dataclasses.asdict(base.report) if base.report else None) == before
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.plan = "optimised"


def test_only_a_trial_the_tissue_cannot_take_is_an_invalid_trial(monkeypatch):
    sc = small_block()
    base = simulate(sc, OpenLoopPlanner())
    calls = []

    def failing(scenario, planner):
        calls.append(planner)
        raise ConvergenceError("x.toml: step 3: Newton did not converge")

    monkeypatch.setattr(so, "simulate", failing)
    opt = so.optimise_stitch(sc, base, tol_mm=1e-9, max_insertions=3)
    assert len(calls) >= 3 and opt.best.exit_error_mm == base.exit_error_mm
    assert np.array_equal(opt.parameters, np.zeros(len(opt.parameter_names)))

    def broken(scenario, planner):
        raise ValueError("a programming error")

    monkeypatch.setattr(so, "simulate", broken)
    with pytest.raises(ValueError, match="a programming error"):
        so.optimise_stitch(sc, base, tol_mm=1e-9, max_insertions=3)
