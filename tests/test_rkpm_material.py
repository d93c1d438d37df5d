"""The two hyperelastic laws point by point: stress = energy gradient, tangent = stress
gradient, the same small-strain moduli, and their opposite behaviour in compression."""

import numpy as np
import pytest

from stitchsim.rkpm.material import MATERIALS, NeoHookean, SaintVenantKirchhoff

from .conftest import LAM, MU


def _gradients(rng, n=6, scale=0.25):
    return scale * rng.normal(size=(n, 2, 2))


@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_stress_is_energy_gradient_and_tangent_is_stress_gradient(rng, name):
    law = MATERIALS[name](LAM, MU)
    grad_u = _gradients(rng)
    F, S, P = law.stress(grad_u)
    A = law.tangent(F, S)
    eps = 1e-6
    for k in range(2):
        for L in range(2):
            d = np.zeros((2, 2))
            d[k, L] = eps
            dW = (law.energy_density(grad_u + d) - law.energy_density(grad_u - d)) / (2 * eps)
            np.testing.assert_allclose(dW, P[:, k, L], rtol=1e-7, atol=1e-10)
            dP = (law.stress(grad_u + d)[2] - law.stress(grad_u - d)[2]) / (2 * eps)
            np.testing.assert_allclose(dP, A[:, :, :, k, L], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(P, np.einsum("nik,nkJ->niJ", F, S), atol=1e-12)
    np.testing.assert_allclose(A, np.transpose(A, (0, 3, 4, 1, 2)), atol=1e-12)  # major sym.


@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_evaluate_in_one_pass_equals_the_separate_calls(rng, name):
    """What the assembly calls (entry by entry) against stress, energy_density and
    tangent; an inverted point has no stress and infinite energy under neo-Hookean."""
    law = MATERIALS[name](LAM, MU)
    grad_u = _gradients(rng, n=50)
    grad_u[0] = [[-2.0, 0.0], [0.0, 0.0]]  # det F = -1
    F, S, P, W, A = law.evaluate(grad_u)
    F1, S1, P1 = law.stress(grad_u)
    for one, separate in ((F, F1), (S, S1), (P, P1), (W, law.energy_density(grad_u)),
                          (A, law.tangent(F1, S1))):
        np.testing.assert_allclose(one[1:], separate[1:], rtol=1e-12, atol=1e-14)
    assert law.evaluate(grad_u, tangent=False)[4] is None
    if name == "neo-hookean":
        assert np.isnan(S[0]).all() and np.isnan(P[0]).all() and W[0] == np.inf


def test_same_small_strain_moduli(rng):
    grad_u = 1e-7 * rng.normal(size=(4, 2, 2))
    p_svk = SaintVenantKirchhoff(LAM, MU).stress(grad_u)[2]
    p_nh = NeoHookean(LAM, MU).stress(grad_u)[2]
    eps = 0.5 * (grad_u + np.transpose(grad_u, (0, 2, 1)))
    linear = 2 * MU * eps + LAM * np.trace(eps, axis1=1, axis2=2)[:, None, None] * np.eye(2)
    np.testing.assert_allclose(p_svk, linear, rtol=1e-5, atol=1e-14)
    np.testing.assert_allclose(p_nh, linear, rtol=1e-5, atol=1e-14)


def test_compression_softens_svk_but_stiffens_neo_hookean():
    # uniaxial plane-strain compression F = diag(stretch, 1)
    stretch = np.linspace(0.3, 1.0, 71)
    grad_u = np.zeros((len(stretch), 2, 2))
    grad_u[:, 0, 0] = stretch - 1
    p_svk = SaintVenantKirchhoff(LAM, MU).stress(grad_u)[2][:, 0, 0]
    p_nh = NeoHookean(LAM, MU).stress(grad_u)[2][:, 0, 0]
    # SVK: P11 = (lam/2 + mu)(s^3 - s), extreme at s = 1/sqrt(3), back to 0 as s -> 0
    np.testing.assert_allclose(p_svk, (LAM / 2 + MU) * (stretch**3 - stretch), atol=1e-12)
    assert stretch[np.argmin(p_svk)] == pytest.approx(1 / np.sqrt(3), abs=0.01)
    assert np.all(np.diff(p_nh) > 0)  # monotone: the tangent stays positive
    assert p_nh[0] < 3 * p_svk.min()


def test_neo_hookean_rejects_inverted_states():
    grad_u = np.array([[[-1.5, 0.0], [0.0, 0.0]]])  # det F = -0.5
    law = NeoHookean(LAM, MU)
    assert law.energy_density(grad_u)[0] == np.inf
    assert np.isnan(law.stress(grad_u)[2]).all()
