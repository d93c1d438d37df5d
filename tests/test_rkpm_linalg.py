"""The sparse solver: PARDISO's two-level factors solved under another thread count."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from stitchsim.rkpm.linalg import SparseSolver, available_backends


def _laplacian(k: int) -> sp.csr_matrix:
    """A 2-D five-point operator on a k x k grid, shifted to be positive definite."""
    line = sp.diags([-1.0, 2.5, -1.0], [-1, 0, 1], shape=(k, k))
    matrix = (sp.kron(sp.identity(k), line) + sp.kron(line, sp.identity(k))).tocsr()
    matrix.sort_indices()
    return matrix


@pytest.mark.skipif("pardiso" not in available_backends(), reason="needs pypardiso (MKL)")
def test_a_solve_under_a_thread_limit_uses_the_factors_thread_count() -> None:
    # MKL's two-level factors (iparm(24) = 1), made on the machine's threads and solved on
    # one, gave a relative residual of 0.5 on this matrix; the solver pins each call to
    # the thread count it was made with
    matrix = _laplacian(40)
    rhs = np.arange(matrix.shape[0], dtype=float) % 7
    solver = SparseSolver("pardiso", symmetric=True)
    solver.factorize(matrix)
    with threadpool_limits(limits=1, user_api=None):
        one = solver.solve(rhs)
        several = solver.solve(np.column_stack([rhs, 2 * rhs]))
    for x, b in ((one, rhs), (several[:, 1], 2 * rhs)):
        assert np.linalg.norm(matrix @ x - b) <= 1e-12 * np.linalg.norm(b)
    # and the pin is undone: the limit's thread count is back after the call
    with threadpool_limits(limits=1, user_api=None):
        solver.solve(rhs)
        assert solver._pardiso._mkl.get_max_threads() == 1


@pytest.mark.parametrize("backend", available_backends())
def test_symmetric_and_general_factors_solve_the_same_system(backend: str) -> None:
    matrix = _laplacian(30)
    rhs = np.sin(np.arange(matrix.shape[0], dtype=float))
    reference = sp.linalg.spsolve(matrix.tocsc(), rhs)
    for symmetric in (True, False):
        solver = SparseSolver(backend, symmetric=symmetric)
        solver.factorize(matrix)
        np.testing.assert_allclose(solver.solve(rhs), reference, rtol=1e-10, atol=1e-12)


@pytest.mark.skipif("pardiso" not in available_backends(), reason="needs pypardiso (MKL)")
@pytest.mark.parametrize("symmetric", [True, False])
def test_single_precision_factors_solve_to_single_precision(symmetric: bool) -> None:
    # a preconditioner's factors: float64 in and out, about 1e-7 relative inside (float32
    # rounding), not the 1e-15 of double-precision factors
    matrix = _laplacian(30)
    rhs = np.sin(np.arange(matrix.shape[0], dtype=float))
    solver = SparseSolver("pardiso", symmetric=symmetric, single_precision=True)
    for scale in (1.0, 3.0):  # a second factorisation reads the new values
        solver.factorize(scale * matrix)
        one = solver.solve(rhs)
        several = solver.solve(np.column_stack([rhs, -rhs]))
        assert one.dtype == several.dtype == np.float64
        for x, b in ((one, rhs), (several[:, 1], -rhs)):
            residual = np.linalg.norm(scale * matrix @ x - b) / np.linalg.norm(b)
            assert 1e-12 < residual < 1e-5


@pytest.mark.parametrize("backend", available_backends())
def test_symmetric_part_of_a_matrix_beyond_int32_keys(backend: str) -> None:
    # 60 000 dofs (30 000 particles): row * n + column exceeds 2^31 past 46 340 dofs; in
    # int32 the mirror search overflowed ("the matrix is not structurally symmetric")
    k = 245
    matrix = _laplacian(k).tolil()
    matrix[0, k * k - 1] = -0.25  # structurally symmetric, numerically not
    matrix[k * k - 1, 0] = -0.75
    matrix = matrix.tocsr()
    matrix.sort_indices()
    assert matrix.shape[0] > 46_340 and matrix.indices.dtype == np.int32
    solver = SparseSolver(backend, symmetric=True)
    solver.factorize_symmetric_part(matrix)
    rhs = np.arange(matrix.shape[0], dtype=float) % 5
    symmetric_part = 0.5 * (matrix + matrix.T)
    x = solver.solve(rhs)
    assert np.linalg.norm(symmetric_part @ x - rhs) < 1e-10 * np.linalg.norm(rhs)
