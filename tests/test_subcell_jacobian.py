"""det F inside the integration cells: the stabilisation's sub-cells see folds that the
cells' smoothed F does not (an hourglass mode), and see a linear field exactly."""

import numpy as np

from stitchsim.insertion.result import TissueLoad
from stitchsim.rkpm import RKPMModel

from .conftest import LAM, MU


def _disc(spacing: float = 2.5):
    return RKPMModel(20.0, 10.0, spacing, LAM, MU).discretization


def test_a_linear_field_has_its_det_f_in_every_sub_cell():
    disc = _disc()
    states = [np.array([[0.1, -0.05], [0.2, 0.3]]), np.array([[-0.4, 0.1], [0.0, -0.2]])]
    columns = np.hstack([disc.particles @ A.T for A in states])
    jac, at, step = disc.smallest_subcell_jacobian(columns)
    expected = [np.linalg.det(np.eye(2) + A) for A in states]
    assert abs(jac - min(expected)) < 1e-10
    assert step == int(np.argmin(expected))
    assert at.shape == (2,)


def test_an_hourglass_mode_folds_the_sub_cells_not_the_cells():
    """The displacement that the cells' smoothed gradients see least, relative to the
    sub-cells' (the mode the stabilisation exists for), scaled until a sub-cell folds:
    every cell keeps det F near 1."""
    disc = _disc()
    ni = disc.integration
    gx, gy = (g.toarray() for g in disc._grad_trial)
    sx, sy = ni.sub_grad_x.toarray(), ni.sub_grad_y.toarray()
    cells = np.vstack([gx, gy])
    subs = np.vstack([sx, sy]) * np.sqrt(np.r_[ni.sub_areas, ni.sub_areas])[:, None]
    # minimise |cells v|^2 / |subs v|^2 over v orthogonal to the constants
    basis = np.linalg.svd(np.ones((1, len(disc.particles))))[2][1:].T
    a, b = basis.T @ cells.T @ cells @ basis, basis.T @ subs.T @ subs @ basis
    from scipy.linalg import eigh
    _, vectors = eigh(a, b, subset_by_index=[0, 0])
    mode = basis @ vectors[:, 0]
    d = np.column_stack([mode, np.zeros_like(mode)])  # u_x only: det F = 1 + du_x/dX
    worst = float(np.min(sx @ mode))
    d *= -2.0 / worst  # the worst sub-cell gets du_x/dX = -2, det F = -1
    jac, _, _ = disc.smallest_subcell_jacobian(d)
    assert jac < -0.5
    cell_jac, _ = disc.smallest_jacobian(disc.displacement_gradient(d))
    assert cell_jac > 0.5


def test_a_folded_tissue_load_says_where():
    load = TissueLoad(1.0, 1.2, 0.3, 0.5, 0.0, -0.09, (33.75, 30.0), 10)
    assert load.folds
    line = load.fold_message()
    assert "-0.09" in line and "(33.8, 30)" in line and "step 10" in line
    assert TissueLoad.from_dict(load.to_dict()) == load
    old = {k: v for k, v in load.to_dict().items() if "subcell" not in k}
    assert TissueLoad.from_dict(old).min_subcell_jacobian is None
    assert not TissueLoad.from_dict(old).folds and TissueLoad.from_dict(old).fold_message() == ""
