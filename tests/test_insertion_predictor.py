"""The cut step's starting guess: the last increment moved with the tip."""

import numpy as np
import pytest

import stitchsim.insertion.loop as loop_module
from stitchsim.insertion import NeedleTissue, simulate
from stitchsim.insertion.predictor import TRANSPORT_RADIUS_MM, step_guess
from stitchsim.rkpm.kernel import cubic_bspline
from stitchsim.scenario import scenario_from_dict


def small_block():
    return scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0,
                                          "thickness_mm": 8.0, "needle_spacing_mm": 1.25},
                               "needle": {"step_rad": 0.16}}, "small")


@pytest.fixture(scope="module")
def disc():
    return NeedleTissue(small_block()).disc


def test_a_linear_increment_moves_exactly(disc, rng):
    """An increment whose coefficients are linear in X near the tip (RK reproduces it) is
    moved by s exactly: Dd(X - s) = Dd(X) - B s, weighted by the window."""
    X = disc.particles[disc.free]
    B = np.array([[0.02, -0.01], [0.005, 0.03]])
    d_prev = 0.1 * rng.standard_normal(X.shape)
    d_n = d_prev + X @ B.T + [0.1, -0.2]
    # in the needle zone (x 12.5-37.5, y 12.5-25 mm), where every support used has the
    # same dilation: RK with per-particle dilations reproduces linear fields only there
    tip_new = np.array([25.0, 19.5])
    shift = np.array([0.4, 0.3])
    guess = step_guess(disc, (d_prev, d_n), tip_new - shift, tip_new)
    distance = np.linalg.norm(X - tip_new, axis=1)
    near = distance < TRANSPORT_RADIUS_MM
    window = cubic_bspline(distance[near] / TRANSPORT_RADIUS_MM)[0] / (2 / 3)  # phi(0) = 2/3
    linear = 2 * d_n - d_prev
    assert np.array_equal(guess[~near], linear[~near])
    moved_by = guess[near] - linear[near]  # -w_I B s
    expected = -(B @ shift)
    w = moved_by @ expected / (expected @ expected)
    assert np.abs(moved_by - np.outer(w, expected)).max() < 1e-12
    assert np.abs(w - window).max() < 1e-9  # the window: 1 at the tip, 0 at the radius


def test_no_move_is_linear_extrapolation(disc, rng):
    X = disc.particles[disc.free]
    d_prev, d_n = rng.standard_normal(X.shape), rng.standard_normal(X.shape)
    tip = np.array([20.0, 12.0])
    linear = 2 * d_n - d_prev
    assert np.array_equal(step_guess(disc, (d_prev, d_n), tip, tip), linear)
    assert np.array_equal(step_guess(disc, (d_prev, d_n), None, tip), linear)
    assert np.array_equal(step_guess(disc, (d_n,), tip - 1.0, tip), d_n)


def test_moving_the_increment_saves_newton_iterations_and_changes_no_result(monkeypatch):
    """The small block's unplanned insertion: fewer Newton iterations than from linear
    extrapolation, the same exit point to the Newton tolerance."""
    moved = simulate(small_block())
    monkeypatch.setattr(loop_module, "step_guess",
                        lambda disc, history, previous, tip: step_guess(disc, history,
                                                                        None, tip))
    linear = simulate(small_block())
    iterations = [sum(s.newton_iterations for s in r.steps) for r in (moved, linear)]
    assert len(moved.steps) == len(linear.steps)
    assert iterations[0] < 0.9 * iterations[1], iterations
    assert abs(moved.exit_error_mm - linear.exit_error_mm) < 1e-8
