"""grasp.force_limit_N holds on every path: a run, a robustness study with a grasp, Table 1's
counter-traction fallback and plan-stitch never report a plan over it as met, and the line
that says so names the force limit."""

import dataclasses

import pytest

import stitchsim.studies.robustness as rb
from stitchsim.cli import main
from stitchsim.planning.plan_stitch import grasp_outcome
from stitchsim.planning.runner import _mark_convergence, plan_failure_message
from stitchsim.scenario import GraspSpec, scenario_from_dict
from stitchsim.studies.table1 import Table1Row, format_markdown, format_table

SMALL = {"tissue": {"width_mm": 50.0, "height_mm": 25.0, "thickness_mm": 8.0,
                    "needle_spacing_mm": 1.25},
         "needle": {"step_rad": 0.16}}


@pytest.fixture(scope="module")
def over_limit():
    """The small block's aim-rule plan with a grasp 3 mm outside the exit, whose limit
    (1e-6 N) any grasp force exceeds: (scenario, outcome)."""
    sc = scenario_from_dict(SMALL, "small")
    spec = GraspSpec(position_mm=float(sc.desired_exit_mm[0]) - 3.0, force_limit_N=1e-6)
    outcome = grasp_outcome(sc, spec, tol_mm=0.05)
    assert outcome.exit_error_mm <= 0.05 and outcome.grasp_force_N > 1e-6
    return dataclasses.replace(sc, grasp=spec), outcome


def test_a_plan_over_the_force_limit_does_not_converge(over_limit):
    _, outcome = over_limit
    marked = _mark_convergence(outcome.result, 0.05)
    assert marked.report.converged is False
    assert "force limit 1e-06 N" in marked.force_limit_exceeded
    line = plan_failure_message(marked)
    assert "force limit 1e-06 N" in line and "\n" not in line


def test_run_with_a_grasp_over_its_force_limit_exits_1_naming_it(over_limit, tmp_path,
                                                                   capsys):
    sc, _ = over_limit
    path = tmp_path / "grasped.toml"
    path.write_text('name = "grasped"\n[tissue]\nwidth_mm = 50.0\nheight_mm = 25.0\n'
                    'thickness_mm = 8.0\nneedle_spacing_mm = 1.25\n[needle]\n'
                    f'step_rad = 0.16\n[grasp]\nposition_mm = {sc.grasp.position_mm}\n'
                    'force_limit_N = 1e-6\n')
    assert main(["run", str(path), "--plan", "none", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "force limit 1e-06 N" in err[0]


def test_robustness_says_when_the_grasp_plan_is_over_the_force_limit(over_limit,
                                                                      monkeypatch):
    sc, outcome = over_limit
    monkeypatch.setattr(rb, "simulate", lambda *a, **k: outcome.result)
    monkeypatch.setattr(rb, "map_ordered", lambda *a, **k: [])
    study = rb.robustness(dataclasses.replace(sc, grasp=None), samples=1, grasp=sc.grasp)
    assert "force limit 1e-06 N" in study.nominal_plan_over_limit
    assert study.to_dict()["nominal_plan_over_limit"] == study.nominal_plan_over_limit
    # and each run over it is counted
    monkeypatch.setattr(rb, "execute", lambda *a, **k: outcome.result)
    sample = rb._run_sample((0, sc, None, {p: 0.0 for p in rb.PARAMETERS}, 0.0, sc.grasp))
    assert set(sample.over_force_limit) == set(rb.STRATEGIES)
    study = dataclasses.replace(study, samples=[sample])
    assert study.summary()["open-loop"]["over_force_limit"] == 1


def test_table1_says_when_its_counter_traction_fallback_is_over_the_force_limit(over_limit):
    _, outcome = over_limit
    row = Table1Row("3x10", 4.0, 1.0, 4.35, 0.01, countertraction=outcome)
    for text in (format_table([row]), format_markdown([row])):
        assert "3x10: counter-traction not met: grasp force" in text
        assert "force limit 1e-06 N" in text
    assert "force limit" in row.to_dict()["countertraction_over_limit"]
