"""Path planning: Algorithm 2 and beyond, Table 1 output, robustness study, bad inputs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stitchsim.errors import InputError
from stitchsim.insertion import execute, simulate
from stitchsim.planning.planners import ClosedLoopPlanner, OpenLoopPlanner
from stitchsim.planning.runner import parse_perturbation, perturbed, run_plan
from stitchsim.scenario import load_scenario, scenario_from_dict
from stitchsim.studies.table1 import Table1Row, format_markdown, format_table
from tests.sweep_support import CHEAP_BASE

ROOT = Path(__file__).resolve().parents[1]
OPEN_LOOP_TARGET_MM = 0.05


def paper(name: str):
    return load_scenario(ROOT / "scenarios" / f"{name}.toml")


def small_block():
    """A quick scenario for the planner-logic tests: a 50 x 25 mm block, 0.16 rad steps."""
    return scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0,
                                          "thickness_mm": 10.0, "needle_spacing_mm": 1.25},
                               "needle": {"step_rad": 0.16}}, "small")


THIN_LIMIT = ("on the thin, cantilevered objects the strip sags under the needle and then "
              "moves with it, so moving the centre barely moves the needle through the tissue: "
              "the aim rule leaves 1.5-4.4 mm "
              "(see README, Limitations)")


#: The known miss on the thin objects: the target assertion, never a crash (a TypeError or a
#: ConvergenceError is a failure, not the expected miss).
THIN_MISS = pytest.mark.xfail(strict=True, raises=AssertionError, reason=THIN_LIMIT)


@pytest.mark.parametrize("name", [
    "block_10x10",
    pytest.param("block_5x10", marks=pytest.mark.slow),
    pytest.param("block_4x10", marks=[pytest.mark.slow, THIN_MISS]),
    pytest.param("block_3x10", marks=THIN_MISS),
])
def test_open_loop_beats_unplanned_and_meets_the_target(name):
    s = paper(name)
    unplanned = simulate(s).exit_error_mm
    planned = run_plan(s, "open-loop").exit_error_mm
    assert planned < unplanned
    assert planned <= OPEN_LOOP_TARGET_MM, (unplanned, planned)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="with the tip search fixed the 0.0003 MPa/mm foundation no longer "
                          "holds the 3x10 strip enough: the aim rule leaves 0.229 mm "
                          "(unplanned 6.69 mm; 4x10 on it: 0.0055 mm); docs/limitations.md")
def test_open_loop_meets_the_target_on_the_thinnest_object_resting_on_a_foundation():
    """The same planner on scenarios/foundation/block_3x10.toml (neo-Hookean tissue on a soft
    foundation, docs/limitations.md): once the strip cannot ride along with the needle, the
    aim rule should reach the exit point."""
    s = load_scenario(ROOT / "scenarios" / "foundation" / "block_3x10.toml")
    planned = run_plan(s, "open-loop").exit_error_mm
    assert planned <= OPEN_LOOP_TARGET_MM < simulate(s).exit_error_mm, planned


def test_open_loop_beats_unplanned_on_the_thinnest_object():
    """The aim rule removes more than half of the error but cannot reach the exit (the
    strip rides with the needle)."""
    s = paper("block_3x10")
    planned, unplanned = run_plan(s, "open-loop").exit_error_mm, simulate(s).exit_error_mm
    assert planned < 0.5 * unplanned
    assert planned > 0.05  # and it does not meet the tolerance: counter-traction does


def test_closed_loop_with_a_perfect_model_is_the_open_loop_plan():
    s = small_block()
    open_loop = simulate(s, OpenLoopPlanner())
    closed = simulate(s, ClosedLoopPlanner())
    a = np.array([st.centre_mm for st in open_loop.steps])
    b = np.array([st.centre_mm for st in closed.steps])
    assert a.shape == b.shape
    assert np.abs(a - b).max() <= 1e-9
    assert abs(open_loop.exit_error_mm - closed.exit_error_mm) <= 1e-9


def test_closed_loop_beats_open_loop_on_a_wrong_model():
    """A stiffer true tissue (on a softer one the small block's coarse steps limit the aim
    rule itself, open or closed loop)."""
    nominal = small_block()
    true = perturbed(nominal, {"mu": 0.3, "friction": -0.3, "thickness": 0.2})
    plan = simulate(nominal, OpenLoopPlanner())
    open_loop = execute(plan.path, true)
    closed = simulate(true, ClosedLoopPlanner())
    assert closed.exit_error_mm < open_loop.exit_error_mm
    assert closed.exit_error_mm < 0.5 * open_loop.exit_error_mm, (open_loop.exit_error_mm,
                                                                closed.exit_error_mm)


def test_iterative_shooting_takes_secant_steps_on_the_exit_error():
    """Run 2 shifts the aim target by minus run 1's signed exit error (the exit follows the
    target one-to-one to first order), and the shooting improves on run 1."""
    s = small_block()
    first = run_plan(s, "open-loop")
    r = run_plan(s, "iterative", iterative_tol_mm=1e-12, iterative_max_runs=2)
    errors, offsets = r.report.iterative_errors_mm, r.report.iterative_offsets_mm
    assert len(errors) == 2 and offsets[0] == 0.0
    assert errors[0] == pytest.approx(first.exit_error_mm, abs=1e-12)
    signed_first = first.underbite_mm * -s.bite.turn_sign  # exit x minus desired x
    assert offsets[1] == pytest.approx(-signed_first, rel=1e-12)
    assert errors[1] < errors[0]
    assert r.exit_error_mm == min(errors)
    assert r.report.converged is False  # 1e-12 mm is out of reach: said, not hidden


def test_literal_paper_rule_is_available_and_helps_on_a_mild_case():
    mild = small_block().with_values(**{"tissue.thickness_mm": 30.0})
    unplanned = simulate(mild).exit_error_mm
    literal = simulate(mild, OpenLoopPlanner(mode="literal")).exit_error_mm
    assert literal < unplanned


def test_table1_text_json_and_markdown_agree(tmp_path):
    rows = [Table1Row("10x10", 1.8912, 0.0004, 1.89, 0.01),
            Table1Row("3x10", None, None, 4.35, 0.01, failure="none: diverged",
                      unplanned_end="numerical_failure", planned_end="left_tissue")]
    text = format_table(rows)
    md = format_markdown(rows)
    assert "1.891" in text and "1.891" in md and "0.0004" in md and "failed" in md
    # how each insertion ended is counted apart, per column
    for out in (text, md):
        assert ("unplanned insertions ended: 0 exit, 0 tear, 0 left_tissue, "
                "0 exit_not_reached, 1 numerical_failure") in out
        assert ("planned insertions ended: 0 exit, 0 tear, 1 left_tissue, "
                "0 exit_not_reached, 0 numerical_failure") in out
    assert rows[1].to_dict()["ends"] == {"unplanned": "numerical_failure",
                                         "planned": "left_tissue", "countertraction": None}
    d = rows[0].to_dict()
    assert set(d) == {"object", "unplanned_mm", "planned_mm", "paper_unplanned_mm",
                      "paper_planned_mm", "reduction_pct", "centre_only_best_mm",
                      "centre_only_verdict", "countertraction_mm", "grasp_position_mm",
                      "grasp_force_N", "ends", "countertraction_over_limit", "tissue_load"}
    assert d["countertraction_mm"] is None and d["tissue_load"]["planned"] is None
    assert d["reduction_pct"] == pytest.approx(100 * (1 - 0.0004 / 1.8912))
    json.dumps({"rows": [r.to_dict() for r in rows]}, allow_nan=False)


def test_table1_jobs_and_plan_stitch_outcomes_say_how_a_failed_run_ended(monkeypatch):
    import stitchsim.planning.plan_stitch as ps
    import stitchsim.studies.table1 as t1
    from stitchsim.errors import ConvergenceError, InsertionEnded

    def left(*args, **kwargs):
        raise InsertionEnded("left_tissue", "x.toml: step 2: the tip left the tissue")

    monkeypatch.setattr(t1, "run_plan", left)
    assert t1._run_job(t1.Job("3x10", small_block(), "none", "none"))[2] == "left_tissue"

    def diverged(*args, **kwargs):
        raise ConvergenceError("x.toml: step 4: Newton did not converge")

    monkeypatch.setattr(ps, "simulate", diverged)
    outcome = ps._aim(small_block(), "centre only, aim rule", 0.05, None)
    assert outcome.end == "numerical_failure"
    assert outcome.to_dict()["end_reason"] == "numerical_failure"


@pytest.mark.slow  # 13 s
def test_robustness_is_deterministic_for_a_seed():
    from stitchsim.studies.robustness import robustness

    a = robustness(small_block(), samples=2, spread=0.2, seed=3, workers=1)
    b = robustness(small_block(), samples=2, spread=0.2, seed=3, workers=2)
    assert a.to_dict() == b.to_dict()
    assert set(a.summary()) == {"none", "open-loop", "closed-loop"}


@pytest.mark.parametrize("text, message", [
    ("lam+0.3", "cannot read"), ("stiffness=0.2", "unknown parameter"),
    ("lam=-1.5", "non-positive"), ("lam=0.1,lam=0.2", "twice"), ("", "empty"),
])
def test_bad_perturbation(text, message):
    with pytest.raises(InputError, match=message):
        parse_perturbation(text)


@pytest.mark.parametrize("argv, fragment", [
    (["run", "scenarios/block_3x10.toml", "--perturb", "lam=abc"], "--perturb"),
    (["run", "scenarios/block_3x10.toml", "--perturb", "young=0.1"], "unknown parameter"),
    (["robustness", "scenarios/block_3x10.toml", "--spread", "-0.1"], "--spread"),
    (["robustness", "scenarios/block_3x10.toml", "--samples", "0"], "--samples"),
    (["run", "scenarios/block_3x10.toml", "--plan", "open-loop", "--tol-mm", "0"], "--tol-mm"),
    (["run", "scenarios/block_3x10.toml", "--plan", "iterative", "--max-runs", "0"],
     "--max-runs"),
    (["table2", "scenarios/block_3x10.toml", "--errors", "0.3,x"], "--errors"),
])
def test_bad_cli_inputs_exit_2_with_one_line(argv, fragment):
    out = subprocess.run([sys.executable, "-m", "stitchsim.cli", *argv], capture_output=True,
                         text=True, cwd=ROOT)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0]




def test_a_plan_that_misses_its_tolerance_says_so_and_exits_1(tmp_path):
    spec = tmp_path / "small.toml"
    spec.write_text(CHEAP_BASE)  # = small_block()
    out = {}
    for tol in ("0.05", "1e-12"):
        path = tmp_path / f"tol{tol}.json"
        out[tol] = subprocess.run([sys.executable, "-m", "stitchsim.cli", "run", str(spec),
                                   "--plan", "open-loop", "--tol-mm", tol, "--json", str(path),
                                   "--quiet"], capture_output=True, text=True, cwd=ROOT)
        out[tol].json = json.loads(path.read_text())
    met, missed = out["0.05"], out["1e-12"]
    assert met.returncode == 0 and met.json["plan_converged"] is True, met.stderr
    assert met.json["plan_error_mm"] == met.json["exit_error_mm"] <= 0.05
    assert missed.returncode == 1 and missed.json["plan_converged"] is False
    lines = [line for line in missed.stderr.strip().splitlines()
             if not line.startswith("stitchsim: warning: ")]  # e.g. a fold inside a cell
    assert len(lines) == 1 and "did not converge" in lines[0] and "steps" in lines[0]
    assert f"{missed.json['exit_error_mm']:.4f} mm" in lines[0]


def test_table2_scan_rows_and_bad_errors():
    from stitchsim.cli import main as cli_main
    from stitchsim.studies.table2 import mismatch_scan

    def main(argv):
        return cli_main(["table2", *argv])

    (row,) = mismatch_scan(small_block(), [0.4], log=lambda _: None)
    assert row.failure is None
    assert row.open_loop_mm < row.unplanned_mm and row.closed_loop_mm < row.open_loop_mm
    assert 0 < row.reduction_pct < 100
    assert main(["scenarios/block_10x10.toml", "--errors", "0.3,x"]) == 2
    assert main(["scenarios/block_10x10.toml", "--errors", "-1"]) == 2


def small_block_file(folder) -> Path:
    """``small_block()`` as a scenario file in ``folder``, for the command line."""
    spec = folder / "small.toml"
    spec.write_text('[tissue]\nwidth_mm = 50.0\nheight_mm = 25.0\nthickness_mm = 10.0\n'
                    'needle_spacing_mm = 1.25\n[needle]\nstep_rad = 0.16\n')
    return spec


@pytest.mark.slow  # about 15 s
def test_table2_refined_gives_each_figure_its_difference_on_the_finer_model(tmp_path):
    spec = small_block_file(tmp_path)
    out = tmp_path / "t2.json"
    run = subprocess.run([sys.executable, "-m", "stitchsim.cli", "table2", str(spec),
                          "--errors", "0.4", "--refine", "spacings", "--json", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    data = json.loads(out.read_text())
    (row,), (finer,) = data["rows"], data["finer"]["rows"]
    assert data["refine"] == "spacings"
    for name in ("unplanned", "open_loop", "closed_loop"):
        assert row[f"{name}_resolution_error_mm"] == pytest.approx(
            abs(row[f"{name}_mm"] - finer[f"{name}_mm"]), abs=1e-12)
    assert row["unplanned_resolution_error_mm"] > 0  # the finer model is another model
    assert f"unplanned {row['unplanned_mm']:.3f} \u00b1 " \
           f"{row['unplanned_resolution_error_mm']:.3f} mm" in run.stdout


@pytest.mark.slow  # about 30 s
def test_robustness_refined_gives_each_statistic_its_difference_on_the_finer_model(tmp_path):
    spec = small_block_file(tmp_path)
    out = tmp_path / "rob.json"
    run = subprocess.run([sys.executable, "-m", "stitchsim.cli", "robustness", str(spec),
                          "--samples", "2", "--spread", "0.2", "--refine", "spacings",
                          "--json", str(out), "--quiet"], capture_output=True, text=True,
                         cwd=ROOT)
    assert run.returncode == 0, run.stderr
    data = json.loads(out.read_text())
    assert data["refine"] == "spacings" and len(data["finer"]["samples"]) == 2
    for name, here in data["summary"].items():
        there = data["finer"]["summary"][name]
        for stat in ("median", "p90", "worst"):
            assert here[f"{stat}_resolution_error_mm"] == pytest.approx(
                abs(here[f"{stat}_mm"] - there[f"{stat}_mm"]), abs=1e-12)
    median = data["summary"]["none"]
    assert f"{median['median_mm']:.4f} \u00b1 {median['median_resolution_error_mm']:.4f}" \
        in run.stdout
    assert "the same on the finer model" in run.stdout


def test_a_refinement_past_the_particle_limit_is_bad_input_before_any_work(tmp_path, capsys):
    from stitchsim.cli import main as cli_main

    uniform = tmp_path / "uniform.toml"
    uniform.write_text('[tissue]\nwidth_mm = 100.0\nheight_mm = 100.0\nthickness_mm = 4.5\n'
                       'spacing_mm = 0.625\nneedle_spacing_mm = 0.625\n')
    for command in ("table2", "robustness"):
        assert cli_main([command, str(uniform), "--refine", "spacings"]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1, lines
        assert "--refine spacings: the finer model is not valid" in lines[0]


def test_robustness_resolution_errors_are_the_statistics_differences():
    from stitchsim.studies.robustness import (
        RobustnessStudy,
        SampleResult,
        resolution_errors,
    )

    def study(errors):
        samples = [SampleResult(i, {}, {"none": e, "open-loop": e / 10, "closed-loop": None},
                                outcomes={"none": "exit", "open-loop": "exit",
                                          "closed-loop": "numerical_failure"})
                   for i, e in enumerate(errors)]
        return RobustnessStudy("x", 0.3, 0, 0.0, 0.0, samples)

    here, finer = study([1.0, 2.0, 3.0]), study([1.5, 2.0, 2.0])
    e = resolution_errors(here, finer)
    assert e["none"]["median_resolution_error_mm"] == pytest.approx(0.0)
    assert e["none"]["worst_resolution_error_mm"] == pytest.approx(1.0)
    assert e["none"]["p90_resolution_error_mm"] == pytest.approx(abs(2.8 - 2.0))
    assert e["none"]["paired_runs"] == 3
    assert e["none"]["sample_resolution_error_median_mm"] == pytest.approx(0.5)
    assert e["none"]["sample_resolution_error_max_mm"] == pytest.approx(1.0)
    assert e["open-loop"]["worst_resolution_error_mm"] == pytest.approx(0.1)
    assert e["closed-loop"] == {"median_resolution_error_mm": None,
                                "p90_resolution_error_mm": None,
                                "worst_resolution_error_mm": None, "paired_runs": 0,
                                "sample_resolution_error_median_mm": None,
                                "sample_resolution_error_max_mm": None}
    # a run that fails on the finer model only: no statistic's error, the pairs still
    failed = study([1.5, 2.0, 2.0])
    failed.samples[0].outcomes["none"] = "numerical_failure"
    e = resolution_errors(here, failed)["none"]
    assert e["median_resolution_error_mm"] is None and e["paired_runs"] == 2
    assert e["sample_resolution_error_max_mm"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="same true tissues"):
        resolution_errors(here, study([1.0, 2.0]))


def test_table2_runs_each_strategy_apart_and_counts_how_each_ended(monkeypatch):
    """One run of a row that left the tissue or failed does not take the others with it;
    every way a run ends is counted apart (a tear still reports its exit error)."""
    import stitchsim.studies.table2 as t2
    from stitchsim.errors import ConvergenceError, InsertionEnded

    class Done:
        exit_error_mm, end_reason, end_message = 0.3, "tear", "the layer over the tip tore"

    def fake_simulate(true, planner=None):
        if planner is None:
            raise InsertionEnded("left_tissue", "x.toml: step 2: the tip left the tissue")
        raise ConvergenceError("x.toml: step 4: Newton did not converge")

    monkeypatch.setattr(t2, "simulate", fake_simulate)
    monkeypatch.setattr(t2, "execute", lambda *a, **k: Done())
    row = t2._scan_job((small_block(), None, 0.4))
    assert (row.unplanned_mm, row.open_loop_mm, row.closed_loop_mm) == (None, 0.3, None)
    assert row.ends == {"unplanned": "left_tissue", "open-loop": "tear",
                        "closed-loop": "numerical_failure"}
    assert "left the tissue" in row.failure and "Newton" in row.failure
    ends = t2.count_row_ends([row, row])
    assert ends["open-loop"]["tear"] == 2 and ends["unplanned"]["left_tissue"] == 2
    assert ends["closed-loop"] == {"exit": 0, "tear": 0, "left_tissue": 0,
                                   "exit_not_reached": 0, "numerical_failure": 2}
    assert "0.300 mm" in t2.format_row(row)


def test_iterative_keeps_its_best_run_and_says_why_it_stopped(monkeypatch):
    import stitchsim.planning.planners
    from stitchsim.errors import ConvergenceError
    from stitchsim.planning.runner import plan_failure_message

    calls = []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise ConvergenceError("step 3: line search failed")
        return simulate(*args, **kwargs)

    monkeypatch.setattr(stitchsim.planning.planners, "simulate", flaky)
    r = run_plan(small_block(), "iterative", iterative_tol_mm=1e-12, iterative_max_runs=4)
    assert len(calls) == 2 and len(r.report.iterative_errors_mm) == 1
    assert r.report.converged is False
    assert "run 2" in r.report.iterative_stopped and "line search" in r.report.iterative_stopped
    message = plan_failure_message(r)
    assert "iterative plan did not converge" in message and "stopped: run 2" in message
    assert np.isfinite(r.exit_error_mm)


def test_robustness_counts_exits_tears_left_tissue_and_numerical_failures_apart(
        monkeypatch):
    """Every way a run ends is named per sample and counted apart in the summary: a run that
    left the tissue, a tear, a result whose final solve failed (a numerical failure: its
    exit error is not among the statistics) and a solve that failed."""
    import pickle

    import stitchsim.studies.robustness as rb
    from stitchsim.errors import ConvergenceError, InsertionEnded

    ended = InsertionEnded("left_tissue", "x.toml: step 3: the needle tip left the tissue")
    assert pickle.loads(pickle.dumps(ended)).outcome == "left_tissue"

    def fake_simulate(true, planner=None, **kwargs):
        if planner is None:
            raise ended
        raise ConvergenceError("x.toml: insertion step 1: line search failed")

    class Done:
        """Stands in for an InsertionResult (within its grasp force limit)."""

        force_limit_exceeded = None

        def __init__(self, error_mm, end_reason, end_message=""):
            self.exit_error_mm, self.end_reason = error_mm, end_reason
            self.end_message = end_message

    replays = iter([Done(0.25, "tear", "the layer over the tip tore"),
                    Done(9.0, "numerical_failure", "the final equilibrium failed")])
    monkeypatch.setattr(rb, "simulate", fake_simulate)
    monkeypatch.setattr(rb, "execute", lambda *a, **k: next(replays))
    svk = small_block().with_values(**{"tissue.material": "svk"})
    samples = [rb._run_sample((i, svk, None, {p: 0.0 for p in rb.PARAMETERS},
                               0.0, None)) for i in range(2)]
    assert samples[0].outcomes == {"none": "left_tissue", "open-loop": "tear",
                                   "closed-loop": "numerical_failure"}
    assert samples[1].outcomes["open-loop"] == "numerical_failure"
    assert samples[1].failures["open-loop"] == "the final equilibrium failed"
    study = rb.RobustnessStudy("small", 0.3, 0, 0.0, 0.0, samples)
    summary = study.summary()
    none = {"exit": 0, "tear": 0, "left_tissue": 2, "exit_not_reached": 0,
            "numerical_failure": 0}
    assert summary["none"] == {"runs": 0, "ends": none, "failed": 0,
                               "neo_hookean_fallbacks": 0, "over_force_limit": 0}
    assert summary["open-loop"]["ends"] == {"exit": 0, "tear": 1, "left_tissue": 0,
                                            "exit_not_reached": 0, "numerical_failure": 1}
    # the numerical failure's 9 mm is not a result: only the tear's exit is
    assert summary["open-loop"]["runs"] == 1 and summary["open-loop"]["worst_mm"] == 0.25
    # a numerical failure of the SVK tissue is tried again neo-Hookean (here it fails too)
    assert samples[0].fallbacks.keys() == {"closed-loop"}
    assert summary["closed-loop"]["failed"] == 2
    assert summary["closed-loop"]["ends"]["numerical_failure"] == 2
    assert summary["closed-loop"]["neo_hookean_fallbacks"] == 2
    assert study.to_dict()["samples"][0]["outcomes"]["none"] == "left_tissue"
    assert study.to_dict()["summary"]["open-loop"]["ends"]["tear"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("changes", [
    # the three +-30 % samples (seed 0) whose SVK tissue has no equilibrium at step 1
    {"lam": -0.1383, "mu": -0.2771, "friction": 0.2574, "cutting": 0.2354, "thickness": -0.1322},
    {"lam": -0.2127, "mu": -0.0825, "friction": -0.1103, "cutting": 0.2863, "thickness": -0.004},
    {"lam": -0.2486, "mu": -0.0723, "friction": 0.1335, "cutting": 0.0017, "thickness": -0.2062},
])
def test_the_softest_robustness_samples_complete(changes):
    """SVK folds under the cutting load at the first step of these true tissues (a
    numerical failure: no equilibrium); neo-Hookean, the default, solves them, and a study
    of SVK tissues runs them neo-Hookean and gets an exit."""
    import stitchsim.studies.robustness as rb
    from stitchsim.errors import ConvergenceError

    nominal = paper("block_10x10").with_values(**{"tissue.material": "svk"})
    with pytest.raises(ConvergenceError, match="insertion step 1"):
        simulate(perturbed(nominal, changes))
    path = simulate(nominal, OpenLoopPlanner()).path
    sample = rb._run_sample((0, nominal, path, changes, 0.0, None))
    assert sample.outcomes == {s: "exit" for s in rb.STRATEGIES}, sample.failures
    assert "none" in sample.fallbacks
    assert simulate(perturbed(paper("block_10x10"), changes)).end_reason == "exit"
    assert all(0 <= sample.errors_mm[s] < 17.76 for s in rb.STRATEGIES)
