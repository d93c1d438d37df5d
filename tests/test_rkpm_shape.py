"""RK shape functions: reproducing conditions, exact gradients, SCNI consistency."""

import numpy as np
import pytest

from stitchsim.rkpm import jittered_particles
from stitchsim.rkpm.integration import nodal_integration
from stitchsim.rkpm.kernel import cubic_bspline
from stitchsim.rkpm.shape import RKShapeFunctions

W, H, h = 40.0, 30.0, 2.5


@pytest.fixture(scope="module")
def jittered_shape() -> RKShapeFunctions:
    return RKShapeFunctions(jittered_particles(W, H, h, amplitude=0.3, seed=7), 2.0 * h)


def test_bspline_is_c2_and_normalised():
    z = np.linspace(0, 1, 200001)
    w, dw = cubic_bspline(z)
    assert w[0] == pytest.approx(2 / 3)
    assert w[-1] == pytest.approx(0.0, abs=1e-15)
    # integral over [-1, 1] is 1/2 (the RK correction makes the normalisation irrelevant)
    assert 2 * np.trapezoid(w, z) == pytest.approx(0.5, rel=1e-8)
    # continuity of value and slope at the knot z = 1/2
    wl, dwl = cubic_bspline(np.array([0.5 - 1e-9]))
    wr, dwr = cubic_bspline(np.array([0.5 + 1e-9]))
    assert wl[0] == pytest.approx(wr[0], abs=1e-8)
    assert dwl[0] == pytest.approx(dwr[0], abs=1e-7)
    assert np.all(cubic_bspline(np.array([1.0, 1.5]))[0] == 0)


def test_reproducing_conditions_on_jittered_layout(jittered_shape, rng):
    pts = rng.uniform([0, 0], [W, H], size=(3000, 2))
    sv = jittered_shape.evaluate(pts, gradients=True)
    X = jittered_shape.particles
    assert np.abs(np.asarray(sv.values.sum(axis=1)).ravel() - 1).max() < 1e-10
    assert np.abs(sv.values @ X - pts).max() < 1e-10
    assert np.abs(np.asarray(sv.grad_x.sum(axis=1))).max() < 1e-9
    assert np.abs(np.asarray(sv.grad_y.sum(axis=1))).max() < 1e-9
    assert np.abs(sv.grad_x @ X - [1.0, 0.0]).max() < 1e-9
    assert np.abs(sv.grad_y @ X - [0.0, 1.0]).max() < 1e-9


def test_gradients_are_exact_not_finite_differences(jittered_shape, rng):
    pts = rng.uniform([1, 1], [W - 1, H - 1], size=(40, 2))
    sv = jittered_shape.evaluate(pts, gradients=True)
    eps = 1e-6
    for k, grad in enumerate((sv.grad_x, sv.grad_y)):
        step = np.zeros(2)
        step[k] = eps
        fd = (jittered_shape.evaluate(pts + step).values
              - jittered_shape.evaluate(pts - step).values) / (2 * eps)
        scale = np.abs(grad).max()
        assert np.abs(fd - grad).max() < 1e-7 * scale


def test_interpolate_is_the_shape_function_products(jittered_shape, rng):
    """``interpolate`` (the tip search's path, no sparse matrices) gives evaluate's sums,
    and reproduces a linear field and its gradient exactly."""
    pts = rng.uniform([0, 0], [W, H], size=(25, 2))
    d = rng.standard_normal((jittered_shape.n_particles, 2))
    sv = jittered_shape.evaluate(pts, gradients=True)
    u, grad = jittered_shape.interpolate(pts, d, gradients=True)
    assert grad.shape == (25, 2, 2)
    assert np.abs(u - sv.values @ d).max() < 1e-14 * np.abs(d).max()
    assert np.abs(grad[:, :, 0] - sv.grad_x @ d).max() < 1e-13 * np.abs(d).max()
    assert np.abs(grad[:, :, 1] - sv.grad_y @ d).max() < 1e-13 * np.abs(d).max()
    A = np.array([[0.3, -1.2], [0.7, 0.4]])
    X = jittered_shape.particles
    u_lin, grad_lin = jittered_shape.interpolate(pts[:1], X @ A.T + [1.0, -2.0], True)
    assert np.abs(u_lin - (pts[:1] @ A.T + [1.0, -2.0])).max() < 1e-10
    assert np.abs(grad_lin[0] - A).max() < 1e-9
    assert jittered_shape.interpolate(pts, d)[1] is None


def test_shape_functions_do_not_interpolate(jittered_shape):
    """Why the clamp needs a proper method: N_I(X_J) != delta_IJ."""
    X = jittered_shape.particles
    nodal = jittered_shape.evaluate(X).values.toarray()
    assert np.median(np.abs(np.diag(nodal) - 1)) > 0.2
    off_diagonal = nodal - np.diag(np.diag(nodal))
    assert np.abs(off_diagonal).max() > 0.05


def test_scni_divergence_consistency_and_linear_gradients(jittered_shape):
    ni = nodal_integration(jittered_shape, W, H)
    X = jittered_shape.particles
    assert ni.areas.sum() == pytest.approx(W * H, rel=1e-12)
    # smoothed gradients reproduce linear fields exactly
    assert np.abs(ni.grad_x @ X - [1, 0]).max() < 1e-10
    assert np.abs(ni.grad_y @ X - [0, 1]).max() < 1e-10
    # integration constraint: sum_c A_c grad~N_I = boundary integral of N_I n.
    # For an interior particle whose support misses the boundary, both sides are 0.
    interior = np.flatnonzero(
        (X[:, 0] > 3 * h) & (X[:, 0] < W - 3 * h) & (X[:, 1] > 3 * h) & (X[:, 1] < H - 3 * h))
    sum_x = ni.grad_x.T @ ni.areas
    sum_y = ni.grad_y.T @ ni.areas
    assert np.abs(sum_x[interior]).max() < 1e-12
    assert np.abs(sum_y[interior]).max() < 1e-12
    # total: sum over I of the boundary integral of N_I n_x = integral of n_x = 0
    assert abs(sum_x.sum()) < 1e-10 and abs(sum_y.sum()) < 1e-10


def test_point_outside_all_supports_is_an_error(jittered_shape):
    with pytest.raises(ValueError, match="covered by"):
        jittered_shape.evaluate(np.array([[W + 50.0, H + 50.0]]))


@pytest.mark.parametrize("dilations", [2, 12])  # per-group trees; more groups than 8: one tree
@pytest.mark.parametrize("n_points", [1, 40, 600])
def test_neighbour_pairs_are_the_supports_that_hold_each_point(dilations, n_points, rng):
    # particles of several dilations (a refined model's mix), points anywhere and exactly
    # on support edges (open squares: an edge point is outside)
    particles = jittered_particles(W, H, h, amplitude=0.3, seed=3)
    dilation = 2.0 * h * (1.0 + np.arange(len(particles)) % dilations / dilations)
    shape = RKShapeFunctions(particles, dilation)
    points = rng.uniform([0.0, 0.0], [W, H], (n_points, 2))
    on_edge = rng.integers(0, len(particles), n_points // 2)
    points[:len(on_edge)] = particles[on_edge] + dilation[on_edge, None] * rng.choice(
        [-1.0, 0.0, 1.0], (len(on_edge), 2))
    point_idx, particle_idx = shape.neighbour_pairs(points)
    inside = np.all(np.abs(points[:, None, :] - particles[None]) < dilation[None, :, None],
                    axis=2)
    expected_point, expected_particle = np.nonzero(inside)  # by point, then particle
    np.testing.assert_array_equal(point_idx, expected_point)
    np.testing.assert_array_equal(particle_idx, expected_particle)
