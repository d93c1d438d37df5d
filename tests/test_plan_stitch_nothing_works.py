"""plan-stitch when nothing works (every strategy fails, or no grasp candidate fits on the
top edge): exit 1 with one line saying so, no traceback, no file."""

from pathlib import Path

import pytest

import stitchsim.planning.plan_stitch as plan_stitch_module
from stitchsim.cli import main
from stitchsim.errors import ConvergenceError
from stitchsim.planning.plan_stitch import grasp_candidates, plan_stitch
from stitchsim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_3X10 = ROOT / "scenarios/block_3x10.toml"


@pytest.fixture
def at_the_free_edge(tmp_path):
    """block_3x10 with its bite at x = 11 mm: the exit point 2.12 mm from the free edge."""
    path = tmp_path / "edge.toml"
    path.write_text(SCENARIO_3X10.read_text().replace("centre_x_mm = 25.0",
                                                      "centre_x_mm = 11.0"))
    return path


def test_every_strategy_failing_is_exit_1_with_one_line(tmp_path, capsys, monkeypatch):
    def diverges(*args, **kwargs):
        raise ConvergenceError("synthetic: Newton diverged")

    monkeypatch.setattr(plan_stitch_module, "simulate", diverges)
    out = tmp_path / "plan.json"
    rc = main(["plan-stitch", str(SCENARIO_3X10), "--json", str(out), "--quiet"])
    io = capsys.readouterr()
    assert rc == 1
    assert io.err.strip().splitlines() == [
        "stitchsim: no strategy tried meets 0.05 mm; all failed (synthetic: Newton diverged)"]
    assert "chosen: none (every strategy failed)" in io.out
    assert list(tmp_path.iterdir()) == []


def test_no_grasp_candidate_on_the_edge_is_exit_1_with_one_line(at_the_free_edge, tmp_path,
                                                                 capsys):
    scenario = load_scenario(at_the_free_edge)
    assert grasp_candidates(scenario) == []
    plan = plan_stitch(scenario, centre_insertions=0)
    assert not plan.met and "no grasp candidate fits" in plan.reason
    assert [o.grasp for o in plan.tried] == [None]
    rc = main(["plan-stitch", str(at_the_free_edge), "--max-insertions", "0", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    assert "no grasp candidate fits" in err[0] and "x = 2.12 mm" in err[0]
