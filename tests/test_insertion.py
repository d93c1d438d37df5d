"""The insertion simulation (Algorithm 1): constraints, force balance, limits, trends."""

from pathlib import Path

import numpy as np
import pytest

from stitchsim.insertion import simulate
from stitchsim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER_UNPLANNED_MM = {"block_10x10": 1.89, "block_5x10": 3.00, "block_4x10": 3.58,
                      "block_3x10": 4.35}


def paper(name: str):
    return load_scenario(ROOT / "scenarios" / f"{name}.toml")


@pytest.fixture(scope="module")
def result_3x10():
    return simulate(paper("block_3x10"))


def test_every_track_point_on_the_arc_after_every_step(result_3x10):
    r = result_3x10
    assert len(r.steps) >= 10  # the grazing 3x10 bite breaks through at step 11-12
    assert max(s.constraint_violation_mm for s in r.steps) < 1e-6
    # and at the end, recomputed independently from the field: each track point's mean
    # position over the wire's radius (the default hold) lies on the needle's circle
    from stitchsim.insertion.problem import NeedleTissue

    needle = r.scenario.needle
    assert needle.track_hold == "wire" and needle.entry_radius_mm == needle.track_hold_radius_mm
    tissue = NeedleTissue(r.scenario)
    held = []
    for point in r.track_reference_mm:
        points, weights = tissue.held_over(point, needle.track_hold_radius_mm)
        held.append(point + weights @ r.displacement(points))
    off = np.linalg.norm(np.array(held) - r.steps[-1].centre_mm, axis=1) - needle.radius_mm
    assert np.abs(off).max() < 1e-6


def test_force_balance_clamp_vs_needle(result_3x10):
    r = result_3x10
    scale = np.linalg.norm(r.needle_force_on_tissue_N)
    assert scale > 0.1
    assert np.linalg.norm(r.clamp_reaction_N + r.needle_force_on_tissue_N) < 1e-6 * scale


def test_the_entry_displacement_is_the_fields_at_the_entry_and_in_the_json(result_3x10):
    r = result_3x10
    from stitchsim.insertion.problem import NeedleTissue

    entry = np.array(r.scenario.entry_point_mm)
    assert np.allclose(r.track_reference_mm[0], entry)
    # held over the wire (the default): the field's mean over the entry's bump
    points, weights = NeedleTissue(r.scenario).held_over(entry, r.scenario.needle.entry_radius_mm)
    u = weights @ r.displacement(points)
    assert r.entry_displacement_mm == pytest.approx(np.linalg.norm(u), abs=1e-9)
    assert abs(np.linalg.norm(r.displacement(entry)[0]) - r.entry_displacement_mm) > 1e-4
    assert r.entry_displacement_mm > 1.0  # the cutting load drags the entry into the strip
    assert r.to_dict()["entry_displacement_mm"] == r.entry_displacement_mm


def test_exit_point_is_on_the_arc_and_the_surface(result_3x10):
    r = result_3x10
    assert r.exit_point_mm[1] == r.scenario.tissue.height_mm
    R = r.scenario.needle.radius_mm
    assert np.linalg.norm(r.exit_point_deformed_mm - r.steps[-1].centre_mm) == pytest.approx(
        R, abs=1e-6)
    assert 0 <= r.exit_crossing_check_mm < 1e-6


def test_near_rigid_tissue_exits_where_intended():
    s = paper("block_10x10")
    s = s.with_values(**{"tissue.lam_MPa": s.tissue.lam_MPa * 1e4,
                         "tissue.mu_MPa": s.tissue.mu_MPa * 1e4})
    r = simulate(s)
    assert r.exit_error_mm < 0.01


def test_no_friction_no_cutting_no_motion():
    s = paper("block_5x10").with_values(**{"needle.friction_N_per_mm": 0.0,
                                           "needle.cutting_force_N": 0.0})
    r = simulate(s)
    assert r.exit_error_mm < 0.01
    assert np.abs(r.displacement_field.coefficients[-1]).max() < 1e-6


def test_underbite_sign_flips_with_the_turning_direction():
    base = paper("block_5x10")
    cw = simulate(base)
    ccw = simulate(base.with_values(**{"bite.direction": "counterclockwise",
                                       "bite.centre_x_mm": 60.0}))
    # both fall short of the intended bite (toward their own entry) ...
    assert cw.underbite_mm > 0 and ccw.underbite_mm > 0
    # ... which lies on opposite sides for the two directions
    assert np.sign(cw.exit_point_mm[0] - cw.desired_exit_mm[0]) == 1
    assert np.sign(ccw.exit_point_mm[0] - ccw.desired_exit_mm[0]) == -1


@pytest.fixture(scope="module")
def paper_results():
    return {name: simulate(paper(name)) for name in PAPER_UNPLANNED_MM}


def test_unplanned_error_grows_as_the_object_thins_as_in_the_paper(paper_results):
    """The paper's order, the calibrated 10x10 on the paper's 1.89 mm; where the material
    folds inside an integration cell (5x10 and 4x10: the tip's load at the entry) the
    result says so and where."""
    errors = {name: r.exit_error_mm for name, r in paper_results.items()}
    ordered = [errors[n] for n in ("block_10x10", "block_5x10", "block_4x10", "block_3x10")]
    assert ordered == sorted(ordered), errors
    assert errors["block_10x10"] == pytest.approx(PAPER_UNPLANNED_MM["block_10x10"], rel=0.01)
    folds = {name: r.tissue_load.folds for name, r in paper_results.items()}
    assert folds == {"block_10x10": False, "block_5x10": True, "block_4x10": True,
                     "block_3x10": False}, folds
    for name in ("block_5x10", "block_4x10"):
        load, scenario = paper_results[name].tissue_load, paper(name)
        entry_x = scenario.bite.centre_x_mm + scenario.needle.radius_mm
        assert load.min_subcell_jacobian < 0 < load.min_jacobian
        assert abs(load.min_subcell_jacobian_at_mm[0] - entry_x) < 1.5


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="not matched: the thin "
                   "objects' converged exits are 2.4-2.6 times the paper's (their tracks run "
                   "2.3-1.1 mm under the surface and break through near the bite centre)")
def test_the_thin_objects_match_the_paper_within_a_factor_2(paper_results):
    for name, r in paper_results.items():
        ratio = r.exit_error_mm / PAPER_UNPLANNED_MM[name]
        assert 0.5 <= ratio <= 2.0, (name, r.exit_error_mm)


@pytest.mark.slow
def test_halving_h_changes_the_10x10_error_by_less_than_10_percent():
    """h = the particle spacing of the tissue (2.5 -> 1.25 mm). The needle zone's spacing is
    tied to the track's point spacing IS = 0.71 mm (constraints denser than the particles
    lock the tissue; particles much denser than the constraints turn each point multiplier
    into a singular point load), so it stays at 0.625 mm."""
    s = paper("block_10x10")
    coarse = simulate(s).exit_error_mm
    fine = simulate(s.with_values(**{"tissue.spacing_mm": s.tissue.spacing_mm / 2})
                    ).exit_error_mm
    assert abs(fine - coarse) < 0.1 * coarse, (coarse, fine)


def test_neo_hookean_matches_svk_on_the_thick_block_and_resists_compression_on_the_strip(
        result_3x10):
    """Same Lamé parameters: where strains stay small (10x10) the exit agrees within 1 %.
    Under the tip of the 3x10 strip the material is compressed hard: SVK, whose stress
    turns back in compression, lets it near collapse (smallest cell det F near 0, and the
    material folds inside a cell), neo-Hookean (the default; energy -> inf as det F -> 0)
    keeps it well away."""
    point = {"needle.track_hold": "point"}  # SVK's model: with the track held over the
    # wire its 3x10 strip inverts beside the entry at step 2
    s = paper("block_10x10").with_values(**point)
    neo = simulate(s).exit_error_mm
    svk = simulate(s.with_values(**{"tissue.material": "svk"})).exit_error_mm
    assert abs(neo - svk) < 0.01 * svk, (svk, neo)
    strip = simulate(paper("block_3x10").with_values(**point, **{"tissue.material": "svk"}))
    svk_load, neo_load = strip.tissue_load, result_3x10.tissue_load
    assert result_3x10.scenario.tissue.material == "neo-hookean"
    assert svk_load.min_jacobian < 0.2 and svk_load.folds, svk_load
    assert neo_load.min_jacobian > 0.5 and not neo_load.folds, neo_load
