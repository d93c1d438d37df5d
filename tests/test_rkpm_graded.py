"""RK shape functions on the graded particle sets the paper scenarios actually use.

Where one support mixes dilations (every refinement transition around the needle), a basis
scaled per particle loses linear reproduction (sum N_I X_I - X reached 0.43 mm on 10x10);
the basis scaled by one length per evaluation point keeps it to round-off."""

from pathlib import Path

import numpy as np
import pytest

from stitchsim.insertion.problem import build_tissue
from stitchsim.rkpm import RKPMModel
from stitchsim.rkpm.model import solution_from_coefficients
from stitchsim.scenario import load_scenario

from .conftest import LAM, MU

SCENARIOS = Path(__file__).parents[1] / "scenarios"


def _graded_model(name: str, halved: bool = False, track_spacing_mm: float | None = None
                  ) -> RKPMModel:
    s = load_scenario(SCENARIOS / f"{name}.toml")
    if halved:
        s = s.with_values(**{"tissue.spacing_mm": s.tissue.spacing_mm / 2,
                             "tissue.needle_spacing_mm": s.tissue.needle_spacing_mm / 2})
    if track_spacing_mm is not None:  # the track zones of ``converge --refine track``
        s = s.with_values(**{"tissue.track_spacing_mm": track_spacing_mm})
    return build_tissue(s)


def _points_at_transitions(model: RKPMModel, rng, n: int) -> np.ndarray:
    """Random points in supports of particles of differing dilation (the transitions)."""
    shape = model.discretization.shape
    fine = shape.particles[shape.dilation < shape.dilation.max()]  # the refined zone
    margin = shape.dilation.max()
    lo = np.maximum(fine.min(axis=0) - margin, 0.0)
    hi = np.minimum(fine.max(axis=0) + margin, [model.width, model.height])
    pts = rng.uniform(lo, hi, size=(20 * n, 2))
    p_idx, i_idx = shape.neighbour_pairs(pts)
    a = shape.dilation[i_idx]
    starts = np.flatnonzero(np.r_[True, np.diff(p_idx) != 0])
    mixed = np.maximum.reduceat(a, starts) > np.minimum.reduceat(a, starts) * (1 + 1e-12)
    chosen = pts[p_idx[starts[mixed]]]
    assert len(chosen) >= n, "the graded model has no refinement transitions"
    return chosen[:n]


@pytest.mark.parametrize("name,halved,track", [("block_10x10", False, None),
                                               ("block_3x10", False, None),
                                               ("block_5x10", True, None),
                                               ("block_10x10", False, 0.15625)])
def test_linear_reproduction_on_graded_models(name, halved, track, rng):
    model = _graded_model(name, halved, track)
    shape = model.discretization.shape
    assert len(np.unique(shape.dilation)) >= 2  # the model is graded (3x10: 1.25 -> 0.625)
    X = shape.particles
    pts = np.vstack([_points_at_transitions(model, rng, 2000),
                     rng.uniform([0, 0], [model.width, model.height], size=(2000, 2))])
    sv = shape.evaluate(pts, gradients=True)
    assert np.abs(np.asarray(sv.values.sum(axis=1)).ravel() - 1).max() < 1e-10
    assert np.abs(sv.values @ X - pts).max() < 1e-10
    assert np.abs(sv.grad_x @ X - [1.0, 0.0]).max() < 1e-10
    assert np.abs(sv.grad_y @ X - [0.0, 1.0]).max() < 1e-10


def test_gradients_at_transitions_are_derivatives(rng):
    model = _graded_model("block_10x10")
    shape = model.discretization.shape
    pts = _points_at_transitions(model, rng, 60)
    sv = shape.evaluate(pts, gradients=True)
    eps = 1e-6
    for k, grad in enumerate((sv.grad_x, sv.grad_y)):
        step = np.zeros(2)
        step[k] = eps
        fd = (shape.evaluate(pts + step).values - shape.evaluate(pts - step).values) / (2 * eps)
        assert np.abs(fd - grad).max() < 1e-6 * np.abs(grad).max()


def test_smoothed_strains_of_a_linear_field_on_a_graded_model():
    """Linear coefficients d_I = A X_I give F = I + A at every integration cell and no
    internal force at the free particles' rows beyond round-off (the integration is
    consistent with the shape functions on the graded set)."""
    model = _graded_model("block_3x10")
    disc = model.discretization
    A = np.array([[0.02, -0.01], [0.015, 0.03]])
    sol = solution_from_coefficients(disc, disc.particles @ A.T)
    rng = np.random.default_rng(3)
    pts = _points_at_transitions(model, rng, 500)
    F = sol.deformation_gradient(pts)
    assert np.abs(F - (np.eye(2) + A)).max() < 1e-10
    # uniform stress: the internal force balances on every particle away from the boundary
    f_int = disc.internal_force_full(sol.coefficients)
    X = disc.particles
    a_max = disc.shape.dilation.max()
    interior = np.all((X > a_max) & (X < [model.width - a_max, model.height - a_max]), axis=1)
    assert interior.sum() > 100
    stress_scale = (LAM + 2 * MU) * np.abs(A).max() * disc.shape.dilation.max()
    assert np.abs(f_int[interior]).max() < 1e-9 * stress_scale
