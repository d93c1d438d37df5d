"""The needle zone under refinement: the bumps' quadrature resolves the particle spacing, the
track refinement of the default is within the tolerance, the entry held over the wire's
size holds the mean displacement there on the needle, and Saint Venant-Kirchhoff's loss of
ellipticity in compression (why SVK has no equilibrium at a finer zone, and neo-Hookean is
the default)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stitchsim.errors import InputError
from stitchsim.needle import BUMP_QUADRATURE_SPACING, bump_points_per_radius, tip_load_points
from stitchsim.scenario import load_scenario, physics_digest


@pytest.mark.parametrize("spacing, expected", [(0.625, 4), (0.3125, 8), (0.15625, 16),
                                               (2.5, 4)])
def test_the_cutting_bump_quadrature_is_finer_than_the_particles(spacing, expected):
    per_radius = bump_points_per_radius(1.5, spacing)
    assert per_radius == expected
    assert 1.5 / per_radius <= BUMP_QUADRATURE_SPACING * spacing + 1e-12
    points, weights = tip_load_points(np.array([25.0, 5.0]), 1.5, 50.0, 10.0, per_radius)
    assert weights.sum() == pytest.approx(1.0)
    # the bump is symmetric about the tip away from the boundary: its centroid is the tip
    assert weights @ points == pytest.approx([25.0, 5.0], abs=1e-12)


def test_a_bump_cut_by_the_surface_is_integrated_to_second_order():
    """The entry's bump is centred on the top edge: its grid's row on the edge takes the
    trapezoid rule's half weight, so the half bump's centroid depth converges at second
    order in the grid (with full weight on the edge it was first order)."""
    tip = np.array([25.0, 10.0])

    def depth(per_radius):
        points, weights = tip_load_points(tip, 0.66, 50.0, 10.0, per_radius)
        assert np.all(points[:, 1] <= 10.0) and weights.sum() == pytest.approx(1.0)
        return 10.0 - (weights @ points)[1]

    exact = depth(256)
    errors = [abs(depth(n) - exact) for n in (4, 8, 16)]
    assert errors[0] < 0.015 * 0.66
    assert errors[0] / errors[1] > 3.5 and errors[1] / errors[2] > 3.5, errors


def test_the_default_track_resolution_error_of_10x10_is_within_the_tolerance():
    """The track zones halved move the 10x10 exit by under max(0.05 mm, 2 %); with the
    cutting bump on 4 points per radius at every level it moved by 0.0507 mm."""
    from stitchsim.resolution import refined
    from stitchsim.studies.convergence import convergence_study, resolution_tolerance_mm

    scenario = load_scenario("scenarios/block_10x10.toml")
    assert refined(scenario, 1, "track").tissue.track_spacing_mm == 0.3125
    study = convergence_study(scenario, 2, refine="track")
    coarse, fine = (lv.exit_error_mm for lv in study.levels)
    assert coarse == pytest.approx(1.8910, abs=5e-5)  # the default model
    assert abs(coarse - fine) <= resolution_tolerance_mm(fine), (coarse, fine)


def test_the_default_model_keeps_its_physics_digest():
    """The stored centre-only verdict is the one for today's scenarios; an entry held over
    a radius of its own is another model."""
    with open("docs/centre_only_verdict.json") as f:
        stored = {o["object"]: o["key"]["scenario_sha256"] for o in json.load(f)["objects"]}
    for name, digest in stored.items():
        scenario = load_scenario(f"scenarios/block_{name}.toml")
        assert physics_digest(scenario) == digest
        held = scenario.with_values(**{"needle.entry_hold_radius_mm": 0.66})
        assert physics_digest(held) != digest


def test_the_entry_hold_is_checked_at_the_edge():
    scenario = load_scenario("scenarios/block_10x10.toml")
    with pytest.raises(InputError, match="entry_hold_radius_mm.*krylov"):
        scenario.with_values(**{"needle.entry_hold_radius_mm": 0.66,
                                "solver.linear_solver": "direct"})
    with pytest.raises(InputError, match="entry_hold_radius_mm.*quarter"):
        scenario.with_values(**{"needle.entry_hold_radius_mm": 3.0})


def test_the_wire_hold_is_the_default_checked_at_the_edge_and_in_the_digest():
    wire = load_scenario("scenarios/block_10x10.toml")
    assert wire.needle.track_hold == "wire"
    assert wire.needle.track_hold_radius_mm == wire.needle.entry_radius_mm == 0.33
    with pytest.raises(InputError, match="track_hold.*krylov"):
        wire.with_values(**{"solver.linear_solver": "direct"})
    with pytest.raises(InputError, match="track_hold"):
        wire.with_values(**{"needle.track_hold": "line"})
    point = wire.with_values(**{"needle.track_hold": "point", "solver.linear_solver": "direct"})
    assert point.needle.track_hold_radius_mm == point.needle.entry_radius_mm == 0
    assert physics_digest(point) != physics_digest(wire)
    # an entry radius of its own overrides the wire's for the entry only
    wide = wire.with_values(**{"needle.entry_hold_radius_mm": 1.0})
    assert wide.needle.entry_radius_mm == 1.0 and wide.needle.track_hold_radius_mm == 0.33


def test_the_wire_hold_keeps_every_track_points_mean_on_the_needle():
    """Held over the wire, every track point's mean position over its bump (cut to the
    body), evaluated from the displacement field itself, lies on the needle's circle after
    a few steps; their own material points need not."""
    from stitchsim.insertion.problem import NeedleTissue
    from stitchsim.insertion.stepwise import CommandedPose, StepwiseInsertion

    scenario = load_scenario("scenarios/block_10x10.toml").with_values(
        **{"needle.track_hold": "wire"})
    tissue = NeedleTissue(scenario)
    insertion = StepwiseInsertion(tissue, CommandedPose(tissue.centre0))
    for _ in range(4):
        step = insertion.advance()
    u = tissue.displacement_function(step.d_free)
    track = step.track.points
    assert len(track) == 5
    off = []
    for point in track:
        points, weights = tissue.held_over(point, 0.33)
        assert np.all(points[:, 1] <= scenario.tissue.height_mm)
        mean = point + weights @ u(points)
        assert np.linalg.norm(mean - step.centre) - tissue.radius == pytest.approx(0, abs=1e-8)
        off.append(abs(np.linalg.norm(point + u(point)[0] - step.centre) - tissue.radius))
    assert max(off) > 1e-4


def test_the_held_entry_keeps_its_mean_displacement_on_the_needle():
    """After the first step the entry's mean position over the bump, evaluated from the
    displacement field itself, lies on the needle's circle; the entry's own material point
    need not."""
    from stitchsim.insertion.problem import NeedleTissue
    from stitchsim.insertion.stepwise import CommandedPose, StepwiseInsertion

    scenario = load_scenario("scenarios/block_10x10.toml").with_values(
        **{"tissue.material": "neo-hookean", "needle.entry_hold_radius_mm": 0.66})
    tissue = NeedleTissue(scenario)
    step = StepwiseInsertion(tissue, CommandedPose(tissue.centre0)).advance()
    u = tissue.displacement_function(step.d_free)
    t = scenario.tissue
    points, weights = tip_load_points(tissue.entry, 0.66, t.width_mm, t.height_mm,
                                      bump_points_per_radius(0.66, tissue.smallest_spacing))
    assert np.all(points[:, 1] <= t.height_mm)  # cut to the body
    mean = tissue.entry + weights @ u(points)
    assert np.linalg.norm(mean - step.centre) - tissue.radius == pytest.approx(0, abs=1e-8)
    own = tissue.entry + u(tissue.entry)[0]
    assert abs(np.linalg.norm(own - step.centre) - tissue.radius) > 1e-4


def _acoustic_min(material, stretch: float) -> float:
    """The smallest acoustic eigenvalue (MPa) at a uniaxial plane-strain stretch."""
    from stitchsim.rkpm.material import smallest_acoustic_eigenvalue

    grad_u = np.array([[[stretch - 1.0, 0.0], [0.0, 0.0]]])
    return float(smallest_acoustic_eigenvalue(material, grad_u, directions=721)[0])


def test_svk_loses_ellipticity_in_compression_and_neo_hookean_does_not():
    """Along the stretch the acoustic tensor of SVK is (lam + 2 mu) (3 l^2 - 1) / 2; over
    all directions it turns negative already below l of about 0.69 with the paper's moduli.
    Neo-Hookean stays elliptic. The finer needle zone resolves compressions beyond that
    beside the entry, where SVK then has no equilibrium (bench/needle_zone.py --step1)."""
    from stitchsim.rkpm.material import NeoHookean, SaintVenantKirchhoff

    lam, mu = 0.189151, 0.147688
    svk, neo = SaintVenantKirchhoff(lam, mu), NeoHookean(lam, mu)
    assert _acoustic_min(svk, 1.0) == pytest.approx(mu)  # shear waves at rest
    grad_u = np.array([[[0.6 - 1.0, 0.0], [0.0, 0.0]]])
    F, S, _ = svk.stress(grad_u)
    along = np.einsum("iJkL,J,L->ik", svk.tangent(F, S)[0], [1.0, 0.0], [1.0, 0.0])
    assert along[0, 0] == pytest.approx((lam + 2 * mu) * (3 * 0.36 - 1) / 2)
    lo, hi = 0.3, 1.0
    for _ in range(50):  # the stretch where SVK stops being elliptic
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _acoustic_min(svk, mid) < 0 else (lo, mid)
    assert 0.65 < hi < 0.72
    assert _acoustic_min(svk, hi + 1e-3) > 0 > _acoustic_min(svk, hi - 1e-3)
    assert all(_acoustic_min(neo, stretch) > 0 for stretch in (0.2, 0.4, 0.6, 0.69, 0.8))


class _Enough(Exception):
    pass


@pytest.mark.parametrize("hold", ["point", "wire"])
@pytest.mark.parametrize("name", ["10x10", "3x10"])
def test_the_needle_zone_halved_is_solvable(name, hold):
    """The paper scenarios with the needle zone at 0.3125 mm get through their first steps,
    the track held at its material points or over the wire (with SVK, the material until
    the neo-Hookean default, step 1 had no equilibrium)."""
    from stitchsim.insertion import simulate

    fine_zone = load_scenario(f"scenarios/block_{name}.toml").with_values(
        **{"tissue.needle_spacing_mm": 0.3125, "needle.track_hold": hold})
    assert fine_zone.tissue.material == "neo-hookean"

    def progress(done, total, message):
        if done >= 3:
            raise _Enough

    with pytest.raises(_Enough):
        simulate(fine_zone, progress=progress)


@pytest.mark.slow  # about 50 s
def test_the_held_entry_at_the_finest_needle_zone_needs_exact_krylov_steps():
    """5x10 with only the entry held over the wire, needle zone 0.15625 mm: the first step's
    load stepping stalls at load 0.8066 with a line search at 8.7e-6 N along Krylov steps
    solved to the Eisenstat-Walker tolerance; with every step solved to round-off
    (``solver.exact_krylov_steps``) it passes. The solver, not the tissue."""
    from stitchsim.errors import ConvergenceError
    from stitchsim.insertion.problem import NeedleTissue
    from stitchsim.insertion.stepwise import CommandedPose, StepwiseInsertion

    held = load_scenario("scenarios/block_5x10.toml").with_values(
        **{"tissue.needle_spacing_mm": 0.15625, "tissue.track_spacing_mm": 0.15625,
           "needle.track_hold": "point", "needle.entry_hold_radius_mm": 0.66})

    def first_step(scenario):
        tissue = NeedleTissue(scenario)
        return StepwiseInsertion(tissue, CommandedPose(tissue.centre0)).advance()

    with pytest.raises(ConvergenceError, match="step 1: .*line search failed"):
        first_step(held)
    step = first_step(held.with_values(**{"solver.exact_krylov_steps": True}))
    assert step.records[-1].constraint_violation_mm < 1e-8


@pytest.mark.parametrize("hold", [{"entry_hold_radius_mm": 1.0},
                                  {"track_hold": "wire", "wire_diameter_mm": 2.0}],
                         ids=["entry", "wire"])
def test_the_held_track_tangent_matches_finite_differences(hold):
    """With the entry (or every track point) held on its mean over a bump the constraint
    rows span particles that share no cell: the matrix-free tangent (what GMRES applies) is
    still the exact derivative of the residual; the assembled one (the preconditioner)
    leaves out the curvature entries outside the stiffness's pattern, a small part of it."""
    from stitchsim.insertion import NeedleTissue
    from stitchsim.insertion.loop import InsertionLoop, _FixedCentre
    from stitchsim.insertion.problem import NeedleTrack, equilibrium_problem
    from stitchsim.insertion.tip import find_new_tip
    from stitchsim.scenario import scenario_from_dict

    scenario = scenario_from_dict(
        {"tissue": {"width_mm": 50.0, "height_mm": 25.0, "thickness_mm": 8.0,
                    "needle_spacing_mm": 1.25, "material": "neo-hookean"},
         "needle": {"step_rad": 0.16, **hold}}, "small")
    tissue = NeedleTissue(scenario)
    loop = InsertionLoop(tissue, _FixedCentre(scenario), None, 0.0)
    state = tissue.initial_state()
    for n in range(1, 7):
        turn = state.turn_rad + tissue.turn * tissue.step_angle
        state = loop.advance(state, n, find_new_tip(tissue, state, turn), turn).state
    assert abs(state.multipliers[0]) > 1e-3  # the entry's curvature term is exercised
    track = NeedleTrack(state.track, state.centre + np.array([0.3, -0.2]), tissue.radius,
                        tissue.turn, state.forces, state.tip_loads)
    problem = equilibrium_problem(tissue, (track,))
    x, lam = state.d_free.ravel(), state.multipliers
    lin = problem(x, lam, True)
    K = lin.tangent_matrix()
    rng = np.random.default_rng(0)
    eps = 1e-6
    for _ in range(3):
        v = rng.standard_normal(x.shape) * 1e-2
        product = lin.apply_stiffness(v)
        fd = (problem(x + eps * v, lam, False).residual
              - problem(x - eps * v, lam, False).residual) / (2 * eps)
        tangent = product + lin.constraint_gradient @ (lin.coupling @ v)
        tangent += lin.low_rank_columns @ (lin.low_rank_rows @ v)
        assert np.linalg.norm(fd - tangent) <= 1e-6 * np.linalg.norm(fd)
        assert np.linalg.norm(K @ v - product) <= 1e-6 * np.linalg.norm(product)


@pytest.mark.slow  # about 90 s
def test_the_5x10_open_loop_plan_holds_on_the_finer_model_with_the_track_held_over_the_wire():
    """The aim rule's plan for 5x10, made at the default resolution and executed with both
    spacings halved: held over the wire (the default) it meets the 0.05 mm a plan is asked
    to meet (0.0048 mm); with the paper's point track it misses by 0.12 mm."""
    from stitchsim.planning.runner import run_plan
    from stitchsim.resolution import refined

    def on_finer(scenario):
        return run_plan(scenario, "open-loop",
                        true_tissue=refined(scenario, 1, "spacings")).exit_error_mm

    wire = load_scenario("scenarios/block_5x10.toml")
    assert on_finer(wire) < 0.01
    assert on_finer(wire.with_values(**{"needle.track_hold": "point"})) > 0.1


@pytest.mark.slow  # about 8 s
def test_the_aim_rule_aims_the_exit_as_the_needle_holds_it():
    """Held over the wire, the exit is where the mean over the wire's radius meets the arc;
    the aim rule aims that mean, so with forceps on 10x10 its plan exits within 1e-4 mm
    (aiming the desired exit's material point it left 0.0067 mm)."""
    from stitchsim.insertion import simulate
    from stitchsim.planning.planners import OpenLoopPlanner

    held = load_scenario("scenarios/block_10x10.toml").with_values(
        **{"grasp.position_mm": 13.62})
    assert held.needle.track_hold == "wire"
    assert simulate(held, OpenLoopPlanner()).exit_error_mm < 1e-4
