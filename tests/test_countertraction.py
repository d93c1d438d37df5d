"""Counter-traction: the grasp constraint, its forces, the whole-stitch optimiser and the
plan-stitch command (issue: thin tissue)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from stitchsim.insertion import execute, simulate
from stitchsim.needle_path import GraspPath, NeedlePath
from stitchsim.planning.plan_stitch import grasp_candidates, grasp_outcome, least_invasive
from stitchsim.planning.planners import OpenLoopPlanner
from stitchsim.planning.stitch_optimiser import DEFAULT_KNOTS, CentreSchedule, optimise_stitch
from stitchsim.results import load_result
from stitchsim.scenario import load_scenario, scenario_from_dict


def small_block(**tissue):
    """The quick 50 x 25 mm block of the insertion tests (exit at x = 16.12 mm)."""
    return scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0,
                                          "thickness_mm": 8.0, "needle_spacing_mm": 1.25,
                                          **tissue},
                               "needle": {"step_rad": 0.16}}, "small")


@pytest.fixture(scope="module")
def grasped_run():
    """The small block, unplanned, with forceps holding the surface at x = 12 mm."""
    return simulate(small_block().with_values(**{"grasp.position_mm": 12.0}))


def test_a_grasp_on_a_near_rigid_tissue_holds_its_jaws_and_changes_little_else():
    """On a block 1000 times stiffer the jaws' material still does exactly what the grasp
    says (held: it stays where it was, though without the grasp it moves by about 1e-3 mm;
    pulled: it follows the jaws, which takes a large force), and the rest hardly changes.
    A grasp constraint that holds nothing fails the first two, not only the last."""
    rigid = small_block(lam_MPa=189.151, mu_MPa=147.688)  # the paper's moduli x 1000
    alone = simulate(rigid)
    held = simulate(rigid.with_values(**{"grasp.position_mm": 12.0}))
    jaw_ends = np.array([[10.5, 25.0], [13.5, 25.0]])
    for step in (1, len(alone.steps) // 2, -1):
        assert np.abs(alone.displacement(jaw_ends, step)).max() > 5e-4
        assert np.abs(held.displacement(jaw_ends, step)).max() < 1e-12
    assert np.linalg.norm(held.grasp_force_on_tissue_N) > 0.1  # holding it takes a force
    pulled = simulate(rigid.with_values(**{"grasp.position_mm": 12.0,
                                           "grasp.pull_mm": (-0.2, 0.0)}))
    jaws_at_end = pulled.path.grasp.offsets_mm[-1]
    assert jaws_at_end[0] < -0.15
    assert np.allclose(pulled.displacement(jaw_ends), jaws_at_end, atol=1e-12)
    assert np.linalg.norm(pulled.grasp_force_on_tissue_N) > 100.0  # dragging a stiff block
    # the rest of the stiff block hardly notices a held grasp
    assert abs(held.exit_error_mm - alone.exit_error_mm) < 0.01
    points = alone.displacement_field.particles
    assert np.abs(held.displacement(points) - alone.displacement(points)).max() < 0.01


def test_clamp_needle_and_grasp_forces_balance(grasped_run):
    r = grasped_run
    grasp = r.grasp_force_on_tissue_N
    assert np.linalg.norm(grasp) > 0.05  # the grasp does carry load on this soft block
    total = r.clamp_reaction_N + r.needle_force_on_tissue_N + grasp
    scale = max(np.linalg.norm(r.clamp_reaction_N), np.linalg.norm(grasp))
    assert np.abs(total).max() < 1e-6 * scale
    # the recorded grasp force of the last step is the multipliers' resultant at the end
    assert np.allclose(r.steps[-1].grasp_force_N, grasp, atol=1e-9)
    assert r.tissue_load.peak_grasp_force_N >= np.linalg.norm(grasp) - 1e-12


def test_the_grasp_reduces_the_ride_and_its_jaws_hold_their_material(grasped_run):
    alone = simulate(small_block())
    assert grasped_run.exit_error_mm < 0.5 * alone.exit_error_mm
    g = grasped_run.path.grasp
    assert g is not None and len(g.centre_mm) == len(grasped_run.path)
    assert np.allclose(g.offsets_mm, 0.0)  # held in place
    jaws = np.column_stack([np.linspace(10.5, 13.5, 5), np.full(5, 25.0)])
    for step in (1, len(grasped_run.steps) // 2, -1):
        assert np.abs(grasped_run.displacement(jaws[[0, -1]], step)).max() < 1e-8


def test_a_pull_moves_the_jaws_by_its_ramp_and_a_plan_with_a_grasp_replays():
    sc = small_block().with_values(**{"grasp.position_mm": 12.0,
                                      "grasp.pull_mm": (-1.0, 0.0)})
    run = simulate(sc, OpenLoopPlanner())
    offsets = run.path.grasp.offsets_mm
    assert np.all(np.diff(-offsets[:, 0]) >= -1e-12)  # ramped in, never back
    assert -1.0 <= offsets[-1, 0] < -0.5 and np.allclose(offsets[:, 1], 0.0)
    jaw = np.array([[10.5, 25.0]])
    assert np.allclose(run.displacement(jaw), offsets[-1], atol=1e-8)
    # the plan, through JSON, executed on its own tissue without the scenario's [grasp]
    path = NeedlePath.from_dict(json.loads(json.dumps(run.path.to_dict())))
    assert isinstance(path.grasp, GraspPath)
    replay = execute(path, small_block())
    assert replay.exit_error_mm == pytest.approx(run.exit_error_mm, abs=1e-6)
    assert np.allclose(replay.grasp_force_on_tissue_N, run.grasp_force_on_tissue_N, atol=1e-6)


def test_the_optimiser_corrects_a_poor_centre_path_and_never_loses_its_start():
    sc = small_block()
    base = simulate(sc)  # the fixed centre: a poor plan to start from (0.83 mm)
    opt = optimise_stitch(sc, base, tol_mm=0.05, knots=(0.5, 1.0), max_insertions=10)
    assert opt.exit_error_mm <= base.exit_error_mm
    assert opt.exit_error_mm < 0.5 * base.exit_error_mm, opt.to_dict()
    assert opt.insertions <= 10 and opt.stopped
    assert any(abs(s) > 0.01 for s in opt.sensitivity)  # the exit responds to the centre
    # its plan is a schedule of the base path: deterministic
    planner = CentreSchedule(base.path, (0.5, 1.0), tuple(map(tuple, opt.parameters.reshape(
        -1, 2))))
    again = simulate(sc, planner)
    assert again.exit_error_mm == pytest.approx(opt.exit_error_mm, abs=1e-9)


@pytest.mark.parametrize("grasp, problem", [
    ("position_mm = 0.5", "must lie on the top edge"),
    ("position_mm = 20.0", "overlap the bite"),
    ("position_mm = 12.0\nwidth_mm = -1.0", "grasp.width_mm: must be in [0.1, 1000]"),
    ("position_mm = 12.0\nforce_limit_N = 0.0", "grasp.force_limit_N: must be in (0, 10000]"),
])
def test_bad_grasp_fields_give_one_line_and_exit_2(tmp_path, grasp, problem):
    path = tmp_path / "bad.toml"
    path.write_text('[tissue]\nwidth_mm = 100.0\nheight_mm = 30.0\n[grasp]\n' + grasp + "\n")
    proc = subprocess.run([sys.executable, "-m", "stitchsim", "plan-stitch", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and problem in lines[0], proc.stderr


def test_plan_stitch_json_and_exit_codes(tmp_path):
    sc = tmp_path / "small.toml"
    sc.write_text('[tissue]\nwidth_mm = 50.0\nheight_mm = 25.0\nthickness_mm = 10.0\n'
                  'needle_spacing_mm = 1.25\n[needle]\nstep_rad = 0.16\n')
    out = tmp_path / "p.json"
    ok = subprocess.run([sys.executable, "-m", "stitchsim", "plan-stitch", str(sc), "--json",
                         str(out), "--quiet"], capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stderr
    data = json.loads(out.read_text())
    assert data["strategy"] == "centre only, aim rule" and data["grasp"] is None
    assert data["exit_error_mm"] <= 0.05 and data["met"] is True
    assert len(data["plan"]["centre_mm"]) == len(data["plan"]["kind"])
    stored = load_result(out)  # what feasibility / render --from-result read
    assert stored.exit_error_mm == pytest.approx(data["exit_error_mm"])
    png = tmp_path / "frame.png"
    frame = subprocess.run([sys.executable, "-m", "stitchsim", "render", str(sc),
                            "--from-result", str(out), "-o", str(png), "--quiet"],
                           capture_output=True, text=True, timeout=600)
    assert frame.returncode == 0, frame.stderr
    assert png.stat().st_size > 10_000
    # a tolerance centre motion cannot meet, no optimiser, no grasp: exit 1 with the reason
    miss = subprocess.run([sys.executable, "-m", "stitchsim", "plan-stitch", str(sc),
                           "--no-grasp", "--tol-mm", "1e-12", "--max-insertions", "0",
                           "--quiet"], capture_output=True, text=True, timeout=600)
    assert miss.returncode == 1
    assert "no strategy tried meets 1e-12 mm" in miss.stderr
    assert "centre only, aim rule: exit error" in miss.stdout


def test_grasp_candidates_lie_outside_the_bite_nearest_first():
    sc = load_scenario("scenarios/block_3x10.toml")
    specs = grasp_candidates(sc)
    exit_x = sc.desired_exit_mm[0]
    gaps = [exit_x - (s.position_mm + s.width_mm / 2) for s in specs]
    assert gaps == sorted(gaps) and gaps[0] >= 0.5 - 1e-9


@pytest.mark.slow
def test_countertraction_meets_the_tolerance_on_3x10_within_the_force_limit():
    sc = load_scenario("scenarios/block_3x10.toml")
    outcomes = [grasp_outcome(sc, spec) for spec in grasp_candidates(sc)]
    chosen = least_invasive(outcomes)
    assert chosen is not None
    assert chosen.exit_error_mm <= 0.05
    assert chosen.grasp_force_N <= chosen.grasp.force_limit_N
    assert chosen.result.tissue_load.min_jacobian > 0.5  # the strip is not folded


@pytest.mark.slow  # 7 s
def test_the_optimiser_leaves_a_plan_within_the_tolerance_as_it_is():
    """10x10: the aim rule meets 0.05 mm, so the optimiser runs no insertion, moves no
    parameter and hands back the aim rule's own insertion, not labelled improved."""
    sc = load_scenario("scenarios/block_10x10.toml")
    aim = simulate(sc, OpenLoopPlanner())
    assert aim.exit_error_mm <= 0.05
    opt = optimise_stitch(sc, aim, tol_mm=0.05, max_insertions=8)
    assert opt.insertions == 0 and not opt.improved
    assert not np.any(opt.parameters) and opt.best.exit_error_mm == aim.exit_error_mm
    assert np.array_equal(opt.best.path.centre_mm, aim.path.centre_mm)


@pytest.mark.slow
def test_the_optimiser_improves_4x10_and_its_best_is_a_real_insertion():
    """(replaces 'never worse than the aim rule', which held by construction: the optimiser
    keeps its best.) On 4x10 it must find a better plan within 8 insertions (0.8118 ->
    0.8094 mm measured; one that never moves fails), and that plan, replayed from its
    parameters, must give the error it reports (a best it did not simulate fails)."""
    sc = load_scenario("scenarios/block_4x10.toml")
    aim = simulate(sc, OpenLoopPlanner())
    opt = optimise_stitch(sc, aim, tol_mm=0.05, max_insertions=8)
    assert opt.start_error_mm == aim.exit_error_mm and opt.insertions <= 8
    assert opt.improved and opt.exit_error_mm < aim.exit_error_mm - 1e-3, opt.to_dict()
    assert opt.best.exit_error_mm == opt.exit_error_mm
    assert any(abs(s) > 0.01 for s in opt.sensitivity)
    planner = CentreSchedule(aim.path, DEFAULT_KNOTS,
                             tuple(map(tuple, opt.parameters.reshape(-1, 2))))
    assert simulate(sc, planner).exit_error_mm == pytest.approx(opt.exit_error_mm, abs=1e-9)
