"""Consistent tangent, quadratic convergence, failure reporting, bad arguments."""

import numpy as np
import pytest

from stitchsim.errors import ConvergenceError
from stitchsim.rkpm import RKPMModel

from .conftest import LAM, MU

MATERIALS = pytest.mark.parametrize("material", ["svk", "neo-hookean"])


def _model(material: str = "svk") -> RKPMModel:
    m = RKPMModel(40.0, 20.0, 2.5, LAM, MU, material=material)
    m.clamp_edge("right")
    m.add_edge_traction("top", x_range=(5, 15), traction=(0.02, 0.0))
    m.add_edge_traction("left", y_range=(5, 15), traction=(-0.01, 0.005))
    return m


@MATERIALS
def test_tangent_matches_directional_finite_difference(rng, material):
    disc = _model(material).discretization
    # a strongly deformed state (not inverted: neo-Hookean is undefined for det F <= 0)
    d_free = rng.normal(scale=0.8 if material == "svk" else 0.3, size=(disc.n_free, 2))
    if material != "svk":
        assert disc.assemble(disc.expand(d_free), False).min_jacobian > 0.2
    K = disc.assemble(disc.expand(d_free)).stiffness
    for _ in range(3):
        direction = rng.normal(size=d_free.shape)
        eps = 1e-6
        f_plus = disc.assemble(disc.expand(d_free + eps * direction), False).internal_force
        f_minus = disc.assemble(disc.expand(d_free - eps * direction), False).internal_force
        fd = ((f_plus - f_minus) / (2 * eps)).ravel()
        exact = K @ direction.ravel()
        assert np.linalg.norm(fd - exact) < 1e-6 * np.linalg.norm(exact)


@MATERIALS
def test_internal_force_is_energy_gradient(rng, material):
    disc = _model(material).discretization
    # without fixed edges test = trial gradients and f_int = dW/dd exactly
    from stitchsim.rkpm.discretization import Discretization

    free_disc = Discretization(disc.particles, 40.0, 20.0, disc.shape.dilation[0],
                               disc.material, {})
    d = rng.normal(scale=0.5 if material == "svk" else 0.3, size=(len(disc.particles), 2))
    v = rng.normal(size=d.shape)
    eps = 1e-6
    dW = (free_disc.strain_energy(d + eps * v) - free_disc.strain_energy(d - eps * v)) / (2 * eps)
    f = free_disc.internal_force_full(d)
    assert dW == pytest.approx(float((f * v).sum()), rel=1e-7)


@MATERIALS
def test_newton_converges_quadratically(material):
    sol = _model(material).solve(load_steps=4)
    history = np.array(sol.residual_histories[-1])
    # e.g. [8.0e-02, 1.2e-03, 1.0e-06, 3.5e-12] N: the number of correct digits doubles
    rel = history / history[0]
    assert len(rel) >= 4 and rel[-1] < 1e-9, history
    # pairs above the round-off floor (a relative residual of ~1e-14 is summation noise)
    tail = [k for k in range(len(rel) - 1) if rel[k] < 0.1 and rel[k + 1] > 1e-12]
    assert len(tail) >= 2, history
    for k in tail:
        assert rel[k + 1] <= rel[k] ** 2, history  # quadratic: |r_k+1| <= C |r_k|^2, C = 1


def test_non_convergence_raises_with_location():
    m = RKPMModel(40.0, 20.0, 5.0, LAM, MU)
    m.clamp_edge("right")
    m.add_edge_traction("left", traction=(50.0, 0.0))  # compressive beyond any SVK limit
    with pytest.raises(ConvergenceError, match=r"load step \d+ .*residual"):
        m.solve(load_steps=1)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(width_mm=-1), "width_mm"),
        (dict(height_mm=float("nan")), "height_mm"),
        (dict(spacing_mm=200.0), "spacing_mm"),
        (dict(lam="soft"), "lam"),
        (dict(mu=0.0), "mu"),
        (dict(material="rubber"), "material"),
    ],
)
def test_bad_constructor_arguments(kwargs, name):
    base = dict(width_mm=40.0, height_mm=20.0, spacing_mm=2.5, lam=LAM, mu=MU)
    base.update(kwargs)
    with pytest.raises(ValueError, match=name):
        RKPMModel(**base)


def test_bad_boundary_and_load_arguments():
    m = RKPMModel(40.0, 20.0, 2.5, LAM, MU)
    with pytest.raises(ValueError, match="edge"):
        m.clamp_edge("front")
    with pytest.raises(ValueError, match="x_range"):
        m.add_edge_traction("top", x_range=(30, 50), traction=(0, 1))
    with pytest.raises(ValueError, match="y_range"):
        m.add_edge_traction("left", x_range=(1, 2), traction=(0, 1))
    with pytest.raises(ValueError, match="traction"):
        m.add_edge_traction("top", traction=(0, float("inf")))
    with pytest.raises(ValueError, match="point"):
        m.add_point_force((50, 5), (0, 1))
    with pytest.raises(ValueError, match="load_steps"):
        m.solve(load_steps=0)


def test_exact_krylov_steps_descend_where_inexact_ones_need_not(monkeypatch):
    """A Newton step solved by GMRES to the Eisenstat-Walker tolerance need not descend
    the merit; the line search then fails at a small residual (the 5x10 strip with its
    entry held, needle zone 0.15625 mm: 8.7e-6 N at step 1). With
    ``exact_krylov_steps`` every step is solved to ``EXACT_FORCING``."""
    import dataclasses

    import scipy.sparse as sp

    import stitchsim.rkpm.solver as solver_mod
    from stitchsim.rkpm.linalg import SparseSolver
    from stitchsim.rkpm.solver import EXACT_FORCING, Linearization, NewtonSettings, newton

    b = np.array([2.0, -1.0, 0.5])

    def problem(x, lam, tangent, screen=False):
        return Linearization(residual=x**3 + x - b,
                             stiffness=sp.csr_matrix(sp.diags(3 * x**2 + 1)))

    exact_step = solver_mod._krylov_step
    etas = []

    def inexact(lin, solver, settings, length_scale, eta):
        etas.append(eta)
        dx, dlam = exact_step(lin, solver, settings, length_scale, eta)
        return (dx, dlam) if eta <= EXACT_FORCING else (-dx, dlam)  # uphill unless exact

    monkeypatch.setattr(solver_mod, "_krylov_step", inexact)
    settings = NewtonSettings(linear_solver="krylov", backend="superlu")
    failed = newton(problem, np.zeros(3), settings=settings, solver=SparseSolver())
    assert not failed.converged and failed.message.startswith("line search failed")
    assert etas == [settings.krylov_rtol]
    etas.clear()
    exact = dataclasses.replace(settings, exact_krylov_steps=True)
    result = newton(problem, np.zeros(3), settings=exact, solver=SparseSolver())
    assert result.converged, result.message
    assert np.abs(result.x**3 + result.x - b).max() < 1e-9
    assert set(etas) == {EXACT_FORCING} and result.iterations == len(etas)


def test_the_scenario_sets_exact_krylov_steps():
    from stitchsim.insertion.problem import newton_settings
    from stitchsim.scenario import load_scenario, physics_digest

    scenario = load_scenario("scenarios/block_10x10.toml")
    assert newton_settings(scenario).exact_krylov_steps is False
    exact = scenario.with_values(**{"solver.exact_krylov_steps": True})
    assert newton_settings(exact).exact_krylov_steps is True
    assert physics_digest(exact) != physics_digest(scenario)
