"""Time one PARDISO solve with a kept factorisation: ``stitchsim.rkpm.linalg.PardisoCall``
against pypardiso's public ``PyPardisoSolver.solve``, on an SPD matrix shaped like the
10x10 tangent (about 5 000 unknowns, about 50 entries a row).

    python bench/pardiso_call.py [--n 72] [--band 3] [--repeat 200]

Both use the same PARDISO settings (``PardisoCall.settings``); pypardiso's call hashes the
matrix and rebuilds the 1-based index arrays each time. Prints the median time of a one-vector solve
for each and their ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp


def matrix(n: int, band: int) -> sp.csr_matrix:
    """An SPD 2D stencil on an n x n grid, (2 band + 1)^2 entries a row."""
    offsets = range(-band, band + 1)
    one = sp.diags([np.full(n - abs(k), -1.0 if k else 2.0 * band) for k in offsets],
                   list(offsets))
    a = sp.kron(one, sp.identity(n)) + sp.kron(sp.identity(n), one)
    a = sp.kron(one, one) * 0.01 + a + sp.identity(n * n) * 1e-3
    a = sp.csr_matrix(a)
    a.sort_indices()
    return a


def median_time(solve, rhs: np.ndarray, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        solve(rhs)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=72)
    parser.add_argument("--band", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=200)
    args = parser.parse_args()

    from stitchsim.rkpm.linalg import PardisoCall, SparseSolver, _pardiso_module

    pypardiso = _pardiso_module()
    if pypardiso is None:
        raise SystemExit("needs pypardiso (MKL)")
    a = matrix(args.n, args.band)
    rhs = np.random.default_rng(0).standard_normal(a.shape[0])
    ours = SparseSolver("pardiso", symmetric=True)
    ours.factorize(a)
    theirs = pypardiso.PyPardisoSolver(mtype=-2)
    for index, value in PardisoCall.settings(symmetric=True):  # only the call differs
        theirs.set_iparm(index, value)
    upper = sp.triu(a, format="csr")
    theirs.factorize(upper)
    x_ours, x_theirs = ours.solve(rhs), theirs.solve(upper, rhs)
    residual = max(np.linalg.norm(a @ x - rhs) / np.linalg.norm(rhs) for x in (x_ours, x_theirs))
    t_ours = median_time(ours.solve, rhs, args.repeat)
    t_theirs = median_time(lambda b: theirs.solve(upper, b), rhs, args.repeat)
    print(f"matrix: {a.shape[0]} unknowns, {a.nnz / a.shape[0]:.0f} entries a row; "
          f"largest relative residual {residual:.1e}")
    print(f"one-vector solve, median of {args.repeat}: PardisoCall {1e3 * t_ours:.2f} ms, "
          f"pypardiso solve {1e3 * t_theirs:.2f} ms, ratio {t_ours / t_theirs:.2f}")


if __name__ == "__main__":
    main()
