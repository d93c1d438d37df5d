"""Accuracy: Timoshenko cantilever (small load), and a large-deformation case vs FEM."""

import numpy as np
import pytest

from stitchsim.rkpm import RKPMModel

from .conftest import LAM, MU

# plane-strain elastic constants from the Lamé parameters
E_MOD = MU * (3 * LAM + 2 * MU) / (LAM + MU)
NU = LAM / (2 * (LAM + MU))
E_PS, NU_PS = E_MOD / (1 - NU**2), NU / (1 - NU)
L, D = 48.0, 12.0
INERTIA = D**3 / 12.0
LOAD = 1e-6  # N per mm thickness: tip deflection 1.3e-5 L, geometrically linear to 1e-5


def timoshenko(X: np.ndarray) -> np.ndarray:
    """Exact cantilever displacement (Timoshenko & Goodier), fixed end x = 0, y from mid-height."""
    x, y = X[:, 0], X[:, 1] - D / 2
    ux = LOAD * y / (6 * E_PS * INERTIA) * ((6 * L - 3 * x) * x + (2 + NU_PS) * (y**2 - D**2 / 4))
    uy = -LOAD / (6 * E_PS * INERTIA) * (3 * NU_PS * y**2 * (L - x)
                                          + (4 + 5 * NU_PS) * D**2 * x / 4 + (3 * L - x) * x**2)
    return np.column_stack([ux, uy])


def parabolic_shear(X: np.ndarray) -> np.ndarray:
    y = X[:, 1] - D / 2
    return np.column_stack([np.zeros_like(y), -LOAD / (2 * INERTIA) * (D**2 / 4 - y**2)])


def cantilever(spacing: float):
    m = RKPMModel(L, D, spacing, LAM, MU)
    m.prescribe_edge_displacement("left", timoshenko)
    m.add_edge_traction("right", traction=parabolic_shear)
    return m.solve(load_steps=1)


def test_cantilever_tip_and_l2_convergence_rate():
    gx, gy = np.meshgrid(np.linspace(0.1, L - 0.1, 160), np.linspace(0.05, D - 0.05, 40))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    exact = timoshenko(pts)
    tip = np.array([[L, D / 2]])
    errors, tip_errors = [], []
    for spacing in (2.0, 1.0, 0.5, 0.25):
        sol = cantilever(spacing)
        u = sol.displacement(pts)
        errors.append(np.sqrt(((u - exact) ** 2).sum() / (exact**2).sum()))
        tip_errors.append(abs(sol.displacement(tip)[0, 1] / timoshenko(tip)[0, 1] - 1))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(rates >= 1.8), (errors, rates)
    assert tip_errors[-1] < 0.01 and tip_errors[-2] < 0.01, tip_errors


@pytest.mark.parametrize("material", ["neo-hookean", "svk"])
def test_large_deformation_matches_independent_fem(material):
    """Stretches beyond 30 %: RKPM at h = 2.5 mm within 1 % of max |u| of P2 FEM, for
    both laws."""
    fem_reference = pytest.importorskip("tests.fem_reference")
    W, H = 60.0, 30.0
    loads = [("left", None, (-0.09, 0.015)), ("top", (0.0, 20.0), (0.0, 0.02))]
    m = RKPMModel(W, H, 2.5, LAM, MU, material=material)
    m.clamp_edge("right")
    m.add_edge_traction("left", traction=loads[0][2])
    m.add_edge_traction("top", x_range=loads[1][1], traction=loads[1][2])
    sol = m.solve(load_steps=10)
    disc = sol.discretization
    F = disc.displacement_gradient(sol.coefficients) + np.eye(2)
    stretches = np.sqrt(np.linalg.eigvalsh(np.einsum("nki,nkj->nij", F, F)))
    assert stretches.max() > 1.3
    gx, gy = np.meshgrid(np.linspace(0, W, 25), np.linspace(0, H, 13))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    fem_fine, fem_coarse = (fem_reference.hyperelastic_fem(W, H, LAM, MU, loads, spacing=h,
                                                           material=material)(pts)
                            for h in (1.25, 2.5))
    u_max = np.linalg.norm(fem_fine, axis=1).max()
    # the reference is converged: halving its mesh moves it by < 0.1 % of max |u|
    assert np.abs(fem_coarse - fem_fine).max() < 1e-3 * u_max
    assert np.abs(sol.displacement(pts) - fem_fine).max() < 0.01 * u_max
