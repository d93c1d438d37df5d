"""The insertion's core: the coupled tangent against finite differences, composable
constraint sets, immutable states, plans as needle poses executed pose by pose, reusable
planners, results that load without the tissue model."""

import dataclasses
import json

import numpy as np
import pytest

import stitchsim
from stitchsim.insertion import NeedleTissue, execute, simulate
from stitchsim.insertion.loop import InsertionLoop, _FixedCentre
from stitchsim.insertion.problem import NeedleTrack, PointHold, equilibrium_problem
from stitchsim.planning.planners import ClosedLoopPlanner, OpenLoopPlanner, make_plan
from stitchsim.planning.runner import perturbed
from stitchsim.results import load_result, save_result
from stitchsim.scenario import scenario_from_dict


def small_block(material="neo-hookean", **needle):
    return scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0,
                                          "thickness_mm": 8.0, "needle_spacing_mm": 1.25,
                                          "material": material},
                               "needle": {"step_rad": 0.16, **needle}}, "small")


def _six_steps(scenario):
    tissue = NeedleTissue(scenario)
    loop = InsertionLoop(tissue, _FixedCentre(tissue.scenario), None, 0.0)
    state = tissue.initial_state()
    for n in range(1, 7):
        from stitchsim.insertion.tip import find_new_tip

        turn = state.turn_rad + tissue.turn * tissue.step_angle
        tip = find_new_tip(tissue, state, turn)
        state = loop.advance(state, n, tip, turn).state
    return tissue, state


@pytest.fixture(scope="module")
def mid_insertion():
    """The tissue and its state after 6 unplanned steps of the small block."""
    return _six_steps(small_block())


@pytest.fixture(scope="module")
def mid_insertion_point():
    """The same with the paper's point-held track, which the direct path can solve."""
    return _six_steps(small_block(track_hold="point"))


@pytest.fixture(scope="module")
def mid_insertion_svk():
    """The same of SVK, which softens in compression: a large centre move inverts it."""
    return _six_steps(small_block("svk"))


def _fd_check(problem, x, lam, rng, eps=1e-6):
    lin = problem(x, lam, True)
    K = lin.tangent_matrix().toarray()  # assembled on demand where the problem is lazy
    for _ in range(3):
        v = rng.standard_normal(x.shape) * 1e-2
        # the matrix-free product the Krylov solver uses is the assembled matrix's
        assert np.linalg.norm(lin.apply_stiffness(v) - K @ v) <= 1e-12 * np.linalg.norm(K @ v)
        plus, minus = problem(x + eps * v, lam, False), problem(x - eps * v, lam, False)
        fd = (plus.residual - minus.residual) / (2 * eps)
        # dR/dx = K + U C + P Q (the solver's bordered form)
        tangent = K @ v + lin.constraint_gradient @ (lin.coupling @ v)
        if lin.low_rank_columns is not None:
            tangent += lin.low_rank_columns @ (lin.low_rank_rows @ v)
        assert np.linalg.norm(fd - tangent) <= 1e-6 * np.linalg.norm(fd), (
            np.linalg.norm(fd - tangent) / np.linalg.norm(fd))
        # dg/dx = U^T (a larger step: g = rho - R cancels 9 mm to ~1e-3 mm)
        big = 100 * eps
        fd_g = (problem(x + big * v, lam, False).constraint_value
                - problem(x - big * v, lam, False).constraint_value) / (2 * big)
        assert np.allclose(fd_g, lin.constraint_gradient.T @ v, rtol=1e-6, atol=1e-12)
    # dR/dlam = U
    w = rng.standard_normal(lam.shape)
    fd_lam = (problem(x, lam + eps * w, False).residual
              - problem(x, lam - eps * w, False).residual) / (2 * eps)
    assert np.allclose(fd_lam, lin.constraint_gradient @ w, rtol=1e-6, atol=1e-12)
    return lin


def test_needle_track_tangent_matches_finite_differences(mid_insertion_point):
    """Material + geometric stiffness, the constraint curvature lam_i / rho_i v v^T, the
    follower friction (into C) and the follower cutting load (low rank P Q) together are
    the exact derivative of the residual: Newton on the coupled problem is quadratic. (The
    track held at points, where the assembled tangent is the whole one; held over the
    wire: ``tests/test_needle_zone.py``.)"""
    tissue, state = mid_insertion_point
    track = NeedleTrack(state.track, state.centre + np.array([0.3, -0.2]), tissue.radius,
                        tissue.turn, state.forces, state.tip_loads)
    problem = equilibrium_problem(tissue, (track,))
    assert np.abs(state.multipliers).max() > 1e-3  # the curvature term is exercised
    lin = _fd_check(problem, state.d_free.ravel(), state.multipliers,
                    np.random.default_rng(0))
    assert lin.low_rank_columns is not None and np.abs(lin.coupling).max() > 0


def test_point_hold_composes_with_the_track_and_holds_its_points(mid_insertion_point):
    """A second constraint set (material points held by a grasper) stacks its multipliers
    after the track's; its tangent is exact and the equilibrium holds the points there."""
    from stitchsim.insertion.problem import solve_equilibrium

    tissue, state = mid_insertion_point
    H = tissue.scenario.tissue.height_mm
    points = np.array([[5.0, H], [6.0, H], [7.0, H]])
    hold = PointHold.of(tissue.disc, points, points + np.array([-0.5, 0.2]))
    track = NeedleTrack(state.track, state.centre, tissue.radius, tissue.turn, state.forces,
                        state.tip_loads)
    lam = np.concatenate([state.multipliers, 0.01 * np.ones(hold.size)])
    _fd_check(equilibrium_problem(tissue, (track, hold)), state.d_free.ravel(), lam,
              np.random.default_rng(1))
    eq = solve_equilibrium(tissue, state, state.track, state.centre, state.forces,
                           state.tip_loads[0], state.d_free, "test", holds=(hold,))
    u = tissue.displacement_function(eq.d_free)(points)
    assert np.abs(points + u - hold.targets).max() < 1e-8
    # the holder pulls: its force has the direction of the imposed move
    assert hold.holding_forces(eq.multipliers[len(state.track):]).sum(axis=0)[0] < 0


def test_states_are_immutable_and_undo_is_the_previous_state(mid_insertion):
    tissue, state = mid_insertion
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.centre = np.zeros(2)
    assert state.previous.n_steps == state.n_steps - 1
    assert len(state.previous.track) == len(state.track) - 1
    assert len(state.history) == state.n_steps + 1


@pytest.fixture(scope="module")
def plan():
    """The planning run of the small block (its ``path`` is the plan)."""
    return simulate(small_block(), OpenLoopPlanner())


def test_make_plan_gives_the_needle_poses_of_the_planning_run(plan):
    path = make_plan(small_block())
    assert path.kind[-1] == "exit" and path.kind.count("cut") >= 10
    assert np.array_equal(path.centre_mm, plan.path.centre_mm)
    assert np.array_equal(path.theta_rad, plan.path.theta_rad)


def test_executing_the_plan_on_its_tissue_reproduces_the_planning_run(plan):
    replay = execute(plan.path, small_block())
    assert len(replay.steps) == len(plan.steps)
    assert abs(replay.exit_error_mm - plan.exit_error_mm) < 1e-6
    assert np.abs(replay.centre_trajectory_mm - plan.centre_trajectory_mm).max() < 1e-9
    assert np.abs(replay.track_reference_mm - plan.track_reference_mm).max() < 1e-6
    assert replay.pose_miss_max_rad < 1e-8


def test_a_plan_executed_on_another_tissue_reaches_its_needle_angles(plan):
    """Pose-driven: each cut step ends with the needle at the commanded angle (the cut
    length is solved for), not after a fixed rotation count."""
    true = perturbed(small_block(), {"mu": -0.3, "cutting": 0.3})
    replay = execute(plan.path, true)
    commanded = plan.path.poses("cut")[1]
    # the last step of either run is where the tip broke through, not a commanded angle
    # (on the softer tissue the tip reaches the surface one cut early)
    n_cuts = min(len(commanded), len(replay.steps)) - 1
    assert n_cuts >= 10
    reached = np.array([s.theta_rad for s in replay.steps[:n_cuts]])
    assert np.abs(reached - commanded[:len(reached)]).max() < 1e-6
    assert replay.pose_miss_max_rad < 1e-6
    # the rotation counts differ from the plan's: the softer tissue moves along the needle
    turns = np.array([s.turn_rad for s in replay.steps[:len(reached)]])
    planned_turns = np.array([s.turn_rad for s in plan.steps[:len(reached)]])
    assert np.abs(turns - planned_turns).max() > 1e-4


def test_planners_are_reusable():
    s = small_block()
    for planner in (OpenLoopPlanner(), ClosedLoopPlanner(noise_mm=0.02, seed=3)):
        first, second = simulate(s, planner), simulate(s, planner)
        assert np.array_equal(first.centre_trajectory_mm, second.centre_trajectory_mm)
        assert first.exit_error_mm == second.exit_error_mm
        assert first.report == second.report


def test_a_stored_result_loads_without_the_tissue_model(plan, tmp_path, monkeypatch):
    path = tmp_path / "r.npz"
    save_result(plan, path)
    import stitchsim.insertion.problem

    def no_model(*args, **kwargs):
        raise AssertionError("the tissue model was rebuilt")

    monkeypatch.setattr(stitchsim.insertion.problem, "build_tissue", no_model)
    loaded = load_result(path)
    points = plan.track_reference_mm
    assert np.allclose(loaded.displacement(points), plan.displacement(points), atol=1e-12)
    assert loaded.report == plan.report
    assert np.array_equal(loaded.path.centre_mm, plan.path.centre_mm)
    assert not hasattr(loaded, "discretization")


def test_json_names_one_per_quantity(plan):
    data = json.loads(json.dumps(plan.to_dict()))
    step = data["steps"][0]
    assert "tip_reference_mm" in step and "tip_mm" not in step
    assert {"theta_rad", "turn_rad", "needle_force_N"} <= set(step)
    assert "plan_converged" not in data or isinstance(data["plan_converged"], bool)
    assert data["path"]["kind"][-1] == "exit"


def test_the_library_front_door():
    r = stitchsim.simulate(small_block())
    assert r.exit_error_mm > 0 and r.steps
    assert stitchsim.load_scenario is not None and stitchsim.execute is execute


def _direct(scenario):
    """The scenario with the old linear solver: a factorisation per Newton iteration (its
    tangent has the stiffness's pattern, so the track is held at points)."""
    assert scenario.needle.track_hold == "point"
    return dataclasses.replace(scenario, solver=dataclasses.replace(scenario.solver,
                                                                    linear_solver="direct"))


def test_the_krylov_path_gives_the_direct_paths_insertion():
    """GMRES on the exact tangent with a reused factorisation (the default) and the old
    direct path reach the same equilibria: the same exit error to 1e-6 mm, the same
    Newton iterations, every track point on the arc to the same tolerance."""
    s = small_block(track_hold="point")
    fast, old = simulate(s), simulate(_direct(s))
    assert s.solver.linear_solver == "krylov"
    assert abs(fast.exit_error_mm - old.exit_error_mm) < 1e-6
    assert len(fast.steps) == len(old.steps)
    assert np.abs(fast.track_reference_mm - old.track_reference_mm).max() < 1e-6
    tol = s.solver.constraint_tol_mm
    for a, b in zip(fast.steps, old.steps, strict=True):
        assert a.constraint_violation_mm <= tol and b.constraint_violation_mm <= tol
    assert (sum(st.newton_iterations for st in fast.steps)
            <= sum(st.newton_iterations for st in old.steps) + len(old.steps))


def test_krylov_newton_meets_the_direct_tolerances(mid_insertion_point):
    """One equilibrium both ways from the same start: both converge to the unchanged test
    (||R|| <= rtol * force scale, max |g| <= constraint_tol) and to the same solution."""
    from stitchsim.rkpm.linalg import SparseSolver
    from stitchsim.rkpm.solver import _converged, newton

    tissue, state = mid_insertion_point
    track = NeedleTrack(state.track, state.centre + np.array([0.3, -0.2]), tissue.radius,
                        tissue.turn, state.forces, state.tip_loads)
    problem = equilibrium_problem(tissue, (track,))
    x0, lam0 = state.d_free.ravel(), state.multipliers
    h = tissue.scenario.tissue.needle_spacing_mm
    settings = tissue.settings
    assert settings.linear_solver == "krylov"
    fast = newton(problem, x0, lam0, settings, SparseSolver(symmetric=True), length_scale=h)
    old = newton(problem, x0, lam0, dataclasses.replace(settings, linear_solver="direct"),
                 SparseSolver(symmetric=tissue.disc.symmetric), length_scale=h)
    assert fast.converged and old.converged
    for result in (fast, old):
        assert _converged(problem(result.x, result.multipliers, False), settings)
    scale = np.abs(old.x).max()
    assert np.abs(fast.x - old.x).max() <= 1e-8 * scale
    assert fast.iterations <= old.iterations + 1


def test_solve_cached_and_the_symmetric_part():
    """K_f^-1 E from the cache equals a fresh solve and is dropped at a refactorisation;
    the symmetric part's factorisation solves (K + K^T) / 2."""
    import scipy.sparse as sp

    from stitchsim.rkpm.linalg import SparseSolver

    rng = np.random.default_rng(1)
    n = 40
    A = sp.random(n, n, density=0.2, random_state=2, format="csr")
    pattern = (A + A.T + sp.identity(n)).tocsr()
    pattern.sort_indices()
    K = pattern.copy()
    K.data = rng.standard_normal(K.nnz) * 0.1
    K = (K + 10 * sp.identity(n)).tocsr()
    K.sort_indices()
    sym = 0.5 * (K + K.T).toarray()
    solver = SparseSolver(symmetric=True)
    solver.factorize_symmetric_part(K)
    E = sp.random(n, 5, density=0.3, random_state=3, format="csc")
    first = solver.solve_cached(E)
    assert np.allclose(sym @ first, E.toarray(), atol=1e-10)
    again = solver.solve_cached(E[:, [4, 0]])
    assert np.array_equal(again, first[:, [4, 0]])
    K2 = K.copy()
    K2.data = K.data * 1.5
    solver.factorize_symmetric_part(K2)
    assert np.allclose(solver.solve_cached(E), first / 1.5, atol=1e-10)


def test_a_damaged_result_file_is_one_input_error(plan, tmp_path):
    """A result file whose JSON lacks a field gives an InputError naming the file."""
    from stitchsim.errors import InputError

    good, bad = tmp_path / "r.npz", tmp_path / "bad.npz"
    save_result(plan, good)
    with np.load(good) as data:
        arrays = dict(data)
    meta = json.loads(bytes(arrays["meta"]).decode())
    del meta["result"]["path"]
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(bad, **arrays)
    with pytest.raises(InputError, match="bad.npz: damaged result file"):
        load_result(bad)


def test_the_tip_point_solves_eq_10_as_levenberg_marquardt_does(mid_insertion, monkeypatch):
    # Newton on the two equations of eq. 10 finds the root LM finds from the same start
    import stitchsim.insertion.tip as tip_module
    from stitchsim.needle import initial_tip_guess

    tissue, state = mid_insertion
    turn = state.turn_rad + tissue.turn * tissue.step_angle
    tip = tip_module.find_new_tip(tissue, state, turn)
    segment = tissue.radius * abs(turn - state.turn_rad)
    u, _ = tissue.disc.evaluate(tip[None, :], tissue.disc.expand(state.d_free))
    assert abs(np.linalg.norm(tip + u[0] - state.centre) - tissue.radius) <= 1e-12
    assert abs(np.linalg.norm(tip - state.track.points[-1]) - segment) <= 1e-12
    guess = initial_tip_guess(state.track.points[-1], state.turn_rad, turn, tissue.radius)
    assert 0 < np.linalg.norm(tip - guess)  # a real solve, not the start
    monkeypatch.setattr(tip_module, "_newton_root", lambda *args: None)  # LM only
    by_lm = tip_module.find_new_tip(tissue, state, turn)
    assert np.max(np.abs(tip - by_lm)) <= 1e-12


def test_insertions_of_one_tissue_share_its_model_and_give_the_same_result():
    from stitchsim.insertion.problem import clear_tissue_models, tissue_model

    clear_tissue_models()
    scenario = small_block()
    cold = simulate(scenario)
    model = tissue_model(scenario)
    warm = simulate(scenario)
    assert tissue_model(scenario) is model  # built once
    assert warm.timing_s["setup"] < cold.timing_s["setup"]
    np.testing.assert_array_equal(warm.displacement_field.coefficients,
                                  cold.displacement_field.coefficients)
    # another material is another model (its stiffness is in the discretisation)
    softer = dataclasses.replace(scenario, tissue=dataclasses.replace(
        scenario.tissue, mu_MPa=0.5 * scenario.tissue.mu_MPa))
    assert tissue_model(softer) is not model
    assert tissue_model(softer).discretization.material.mu != model.discretization.material.mu


def test_screened_line_search_trials_change_nothing_but_the_work(mid_insertion_svk):
    """The line search asks for its trial states with ``screen=True``: an inverted one comes
    back with only its reason (no material, constraints or tangent). Newton's iterates,
    histories and verdicts are bitwise those of unscreened trials, on a centre move (4 mm)
    whose line searches halve through inverted states and finally fail on them (SVK:
    neo-Hookean takes that move)."""
    from stitchsim.rkpm.linalg import SparseSolver
    from stitchsim.rkpm.solver import newton

    tissue, state = mid_insertion_svk
    track = NeedleTrack(state.track, state.centre + np.array([4.0, 0.0]), tissue.radius,
                        tissue.turn, state.forces, state.tip_loads)
    problem = equilibrium_problem(tissue, (track,))
    screened = {"inverted": 0}

    def counting(x, lam, tangent=True, screen=False):
        lin = problem(x, lam, tangent, screen)
        if lin.invalid:
            screened["inverted"] += 1
            assert screen and np.isnan(lin.residual).all() and lin.stiffness is None
            full = problem(x, lam, tangent)  # the same reason from the full linearisation
            assert full.invalid == lin.invalid and np.isfinite(full.residual).all()
        return lin

    def unscreened(x, lam, tangent=True, screen=False):
        return problem(x, lam, tangent)

    x0, lam0 = state.d_free.ravel(), state.multipliers
    h = tissue.scenario.tissue.needle_spacing_mm
    runs = [newton(p, x0, lam0, tissue.settings, SparseSolver(symmetric=True), length_scale=h)
            for p in (counting, unscreened)]
    assert screened["inverted"] >= 8  # halvings through inverted states, then a failure
    fast, full = runs
    assert not fast.converged and "material inverted" in fast.message
    assert (fast.message, fast.iterations, fast.residual_history) == (
        full.message, full.iterations, full.residual_history)
    np.testing.assert_array_equal(fast.x, full.x)
    np.testing.assert_array_equal(fast.multipliers, full.multipliers)
    # an admissible state: screening changes nothing
    a, b = problem(x0, lam0, True, screen=True), problem(x0, lam0, True)
    assert not a.invalid
    np.testing.assert_array_equal(a.residual, b.residual)


def _solver(scenario, **values):
    return dataclasses.replace(scenario, solver=dataclasses.replace(scenario.solver, **values))


def test_the_solver_options_go_from_the_scenario_to_newton():
    """``[solver]`` is the one place the linear solver is chosen: its backend and the
    preconditioner's precision reach the factorisation, and SuperLU gives PARDISO's
    insertion (the same equilibria to the Newton tolerances)."""
    from stitchsim.insertion.problem import newton_settings
    from stitchsim.rkpm.linalg import available_backends

    s = small_block()
    assert newton_settings(s).backend is None  # auto: the fastest here
    superlu = _solver(s, backend="superlu", single_precision_preconditioner=False)
    tissue = NeedleTissue(superlu)
    assert tissue.solver.backend == "superlu" and not tissue.solver.single_precision
    if "pardiso" in available_backends():
        assert NeedleTissue(s).solver.single_precision
        assert abs(simulate(superlu).exit_error_mm - simulate(s).exit_error_mm) < 1e-6


def test_a_backend_this_machine_lacks_is_bad_input(monkeypatch):
    import stitchsim.rkpm.linalg as linalg
    from stitchsim.errors import InputError

    monkeypatch.setattr(linalg, "available_backends", lambda: ["superlu"])
    s = _solver(small_block(), backend="pardiso")
    with pytest.raises(InputError, match=r"solver\.backend: .*not available here"):
        NeedleTissue(s)
