"""Reproducing kernel (RK) shape functions with a linear basis, and their exact gradients.

For particles X_I with kernels phi_I of half-width a_I (``kernel.tensor_kernel``) and
the linear basis H(Y) = [1, Y_1, Y_2]^T evaluated at the scaled offset
Y_I = (X - X_I) / s(X), with one length s(X) for all particles at an evaluation point:

    M(X)   = sum_I H(Y_I) H(Y_I)^T phi_I(X)                      (moment matrix, 3x3)
    b(X)   = M(X)^{-1} H(0)                                      (correction vector)
    N_I(X) = b(X)^T H(Y_I) phi_I(X)                              (paper eq. 3)

The particle volumes dV_I of eq. 3 multiply both M and the kernel sum and so
cancel in N_I; they are omitted. N_I reproduces every linear field exactly:
sum_I N_I = 1 and sum_I N_I X_I = X, also where a support mixes dilations.

The length s only conditions M: with D = diag(1, 1/s, 1/s), H_s = D H_1, M_s = D M_1 D and
b_s = D^-1 M_1^-1 e_0, so N_I = e_0^T M_1^-1 H_1 phi_I does not depend on s, and s(X) is
taken as the largest a_I whose support holds X (so |Y_I| <= 1 at every pair). A basis
scaled per particle, Y_I = (X - X_I) / a_I, is no basis of one space where the a_I differ:
it keeps sum N_I = 1 but loses linear reproduction there.

Gradients are exact, including the derivative of the moment matrix:

    d_k b   = -M^{-1} (d_k M) b
    d_k N_I = (d_k b)^T H_I phi_I + b^T (d_k H_I) phi_I + b^T H_I d_k phi_I,

with d_k H_I = [0, delta_1k / s, delta_2k / s]^T (s piecewise constant in X: N_I does not
depend on it, so neither do its derivatives). Everything is vectorised over
(evaluation point, particle) pairs found with a ``scipy.spatial.cKDTree``
Chebyshev-ball query (the tensor-product kernel's support is a square).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from stitchsim.rkpm.kernel import tensor_kernel


@dataclass(frozen=True)
class ShapeValues:
    """Shape functions at n evaluation points as CSR matrices of shape (n, n_particles).

    All three share the same sparsity pattern (the kernel supports).

    Attributes:
        values: ``values[p, I] = N_I(X_p)``, dimensionless.
        grad_x: dN_I/dX, 1/mm; None when gradients were not requested.
        grad_y: dN_I/dY, 1/mm; None when gradients were not requested.
    """

    values: sp.csr_matrix
    grad_x: sp.csr_matrix | None = None
    grad_y: sp.csr_matrix | None = None


class RKShapeFunctions:
    """Linear-basis RK shape functions on a fixed set of particles.

    Args:
        particles: (N, 2) float, reference coordinates of the particles, mm.
        dilation: kernel support half-width a, mm: a scalar, or (N,) one value per
            particle.
    """

    def __init__(self, particles: NDArray[np.float64], dilation: float | NDArray[np.float64]):
        self.particles = np.ascontiguousarray(particles, dtype=float)
        n = len(self.particles)
        self.dilation = np.broadcast_to(np.asarray(dilation, dtype=float), (n,)).copy()
        self._tree = cKDTree(self.particles)
        self._max_dilation = float(self.dilation.max())
        # particles grouped by dilation (a refined model has a few values), a tree each:
        # points are paired with each group at its own radius, not all at the largest
        # (which near the needle returned 10x the pairs kept)
        values = np.unique(self.dilation)
        self._dilation_groups = [] if len(values) > 8 else [
            (float(a), members, cKDTree(self.particles[members]))
            for a in values for members in [np.flatnonzero(self.dilation == a)]]

    @property
    def n_particles(self) -> int:
        """N, the number of particles."""
        return len(self.particles)

    def neighbour_pairs(self, points: NDArray[np.float64]) -> tuple[np.ndarray, np.ndarray]:
        """(point index, particle index) pairs with the point inside the particle's support.

        Sorted by point then particle, so every result built from them is deterministic.

        Args:
            points: (n, 2) or (2,) float, reference points, mm.

        Returns:
            (point indices, particle indices): two (pairs,) int arrays.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        if self._dilation_groups:
            # each dilation group's tree against a tree of the points at the group's
            # radius, as (i, j) arrays: no Python lists, and no pairs beyond a particle's
            # own support radius (faster than a ball query per point)
            point_tree = cKDTree(points)
            point_parts, particle_parts = [], []
            for a, members, tree in self._dilation_groups:
                near = tree.sparse_distance_matrix(point_tree, a, p=np.inf,
                                                   output_type="ndarray")
                point_parts.append(near["j"].astype(np.int64))
                particle_parts.append(members[near["i"]])
            point_idx = np.concatenate(point_parts)
            particle_idx = np.concatenate(particle_parts)
        elif len(points) <= 256:
            # many dilations, a few points: the particle tree's ball query per point at
            # the largest radius
            found = self._tree.query_ball_point(points, self._max_dilation, p=np.inf)
            counts = np.fromiter(map(len, found), dtype=np.int64, count=len(found))
            point_idx = np.repeat(np.arange(len(points), dtype=np.int64), counts)
            particle_idx = np.fromiter(itertools.chain.from_iterable(found), dtype=np.int64,
                                       count=int(counts.sum()))
        else:
            # many points, many dilations: each particle's own support square queried on a
            # tree of the points
            found = cKDTree(points).query_ball_point(self.particles, self.dilation, p=np.inf,
                                                     return_sorted=False)
            counts = np.fromiter(map(len, found), dtype=np.int64, count=len(found))
            particle_idx = np.repeat(np.arange(len(found), dtype=np.int64), counts)
            point_idx = np.fromiter(itertools.chain.from_iterable(found), dtype=np.int64,
                                    count=int(counts.sum()))
        offset = np.abs(points[point_idx] - self.particles[particle_idx])
        inside = np.all(offset < self.dilation[particle_idx, None], axis=1)
        point_idx, particle_idx = point_idx[inside], particle_idx[inside]
        # by point, then particle: one sort of the unique keys (half lexsort's time)
        order = np.argsort(point_idx * self.n_particles + particle_idx)
        return point_idx[order], particle_idx[order]

    def overlapping_pairs(self) -> np.ndarray:
        """Particle pairs (I, J), I != J, whose open support squares overlap,
        |X_I - X_J|_inf < a_I + a_J. Per pair of dilation groups at the sum of their
        dilations (one query at twice the largest returns many more pairs on the refined
        models), else one query at twice the largest.

        Returns:
            (k, 2) int particle indices, each pair in one order or both.
        """
        groups = self._dilation_groups
        if not groups:
            pairs = self._tree.query_pairs(2.0 * self._max_dilation, p=np.inf,
                                           output_type="ndarray")
        else:
            parts = []
            for g, (a_g, members_g, tree_g) in enumerate(groups):
                for a_h, members_h, tree_h in groups[g:]:
                    near = tree_g.sparse_distance_matrix(tree_h, a_g + a_h, p=np.inf,
                                                         output_type="ndarray")
                    i, j = members_g[near["i"]], members_h[near["j"]]
                    parts.append(np.column_stack([i, j])[i != j])
            pairs = np.concatenate(parts)
        a = self.dilation
        gap = np.abs(self.particles[pairs[:, 0]] - self.particles[pairs[:, 1]]).max(axis=1)
        return pairs[gap < (a[pairs[:, 0]] + a[pairs[:, 1]]) * (1 - 1e-12)]

    def evaluate(self, points: NDArray[np.float64], gradients: bool = False) -> ShapeValues:
        """Shape functions (and optionally their gradients) at reference points.

        Args:
            points: (n, 2) or (2,) float, reference points, mm.
            gradients: also dN_I/dX and dN_I/dY.

        Returns:
            The ``ShapeValues``, (n, N) CSR matrices.

        Raises:
            ValueError: a point is covered by fewer than 3 supports, or its moment matrix
                is singular (collinear particles in its support).
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        indptr, i_idx, values, grads = self._pair_values(points, gradients)
        shape = (len(points), self.n_particles)
        to_csr = lambda data: sp.csr_matrix((data, i_idx, indptr), shape=shape)  # noqa: E731
        if not gradients:
            return ShapeValues(to_csr(values))
        return ShapeValues(to_csr(values), to_csr(grads[0]), to_csr(grads[1]))

    def interpolate(self, points: NDArray[np.float64], coefficients: NDArray[np.float64],
                    gradients: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """u(X_p) = sum_I N_I(X_p) d_I and, optionally, grad u [p, i, J] = du_i/dX_J:
        ``evaluate``'s products without its sparse matrices (whose construction costs more
        than the sums for a few points, as in the tip search).

        Args:
            points: (n, 2) or (2,) float, reference points, mm.
            coefficients: (N, c) float coefficients d (displacements: mm).
            gradients: also grad u.

        Returns:
            (u, grad u): (n, c) float, in the units of ``coefficients``, and (n, c, 2)
            float, those units per mm (None without ``gradients``).

        Raises:
            ValueError: as ``evaluate``.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        indptr, i_idx, values, grads = self._pair_values(points, gradients)
        d = np.asarray(coefficients, dtype=float)[i_idx]  # (pairs, c)
        starts = indptr[:-1]
        u = np.add.reduceat(values[:, None] * d, starts, axis=0)
        if not gradients:
            return u, None
        grad = np.stack([np.add.reduceat(g[:, None] * d, starts, axis=0) for g in grads],
                        axis=2)
        return u, grad

    def _pair_values(self, points: np.ndarray, gradients: bool
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
        """(CSR row pointer over the points, particle of each pair, N_I(X_p) per pair, and
        with ``gradients`` [dN_I/dX, dN_I/dY] per pair) for the (point, particle) pairs of
        ``neighbour_pairs`` (sorted by point)."""
        n_points = len(points)
        p_idx, i_idx = self.neighbour_pairs(points)
        a = self.dilation[i_idx]
        d = points[p_idx] - self.particles[i_idx]  # X - X_I
        phi, dphi_x, dphi_y = tensor_kernel(d[:, 0], d[:, 1], a)
        counts = np.bincount(p_idx, minlength=n_points)
        if np.any(counts < 3):
            bad = int(np.flatnonzero(counts < 3)[0])
            raise ValueError(
                f"point {points[bad].tolist()} is covered by {counts[bad]} particle supports; "
                "the linear basis needs at least 3 (increase the dilation or check the point)"
            )
        # p_idx is sorted, so the CSR row pointer follows from the counts.
        indptr = np.concatenate([[0], np.cumsum(counts)])
        # one basis length per point, s(X) = max a_I over its supports (module docstring)
        basis_length = np.maximum.reduceat(a, indptr[:-1])[p_idx]
        y1, y2 = d[:, 0] / basis_length, d[:, 1] / basis_length  # H(Y_I) = [1, y1, y2]

        def symmetric_sum(entries: tuple[np.ndarray, ...]) -> np.ndarray:
            """(n_points, 3, 3) symmetric matrices from the per-pair weights of their six
            distinct entries (00, 01, 02, 11, 12, 22), summed over each point's pairs."""
            out = np.empty((n_points, 3, 3))
            for (i, j), weights in zip(_UPPER, entries, strict=True):
                out[:, i, j] = np.bincount(p_idx, weights=weights, minlength=n_points)
                out[:, j, i] = out[:, i, j]
            return out

        y11, y12, y22 = y1 * y1, y1 * y2, y2 * y2
        moment = symmetric_sum((phi, y1 * phi, y2 * phi, y11 * phi, y12 * phi, y22 * phi))
        cond = _condition_bound(moment)
        if not np.all(np.isfinite(cond)) or np.max(cond) > 1e12:
            cond = np.linalg.cond(moment)  # the bound is not enough: the exact 2-norm one
        if not np.all(np.isfinite(cond)) or np.max(cond) > 1e12:
            bad = int(np.argmax(np.where(np.isfinite(cond), cond, np.inf)))
            raise ValueError(
                f"singular RK moment matrix at point {points[bad].tolist()} "
                "(particles in its support are collinear; increase the dilation)"
            )
        rhs = np.zeros((n_points, 3, 1))
        rhs[:, 0] = 1.0
        correction = np.linalg.solve(moment, rhs)[:, :, 0]  # b(X), (n, 3)
        b_pair = correction[p_idx]
        bh = b_pair[:, 0] + b_pair[:, 1] * y1 + b_pair[:, 2] * y2  # b^T H_I
        values = bh * phi
        if not gradients:
            return indptr, i_idx, values, []

        # d_k M = sum_I (d_k H_I H_I^T + H_I d_k H_I^T) phi_I + H_I H_I^T d_k phi_I, with
        # d_k H_I = e_k / s; both d_k b = -M^-1 (d_k M) b from one batched solve
        inv_s = 1.0 / basis_length
        dmoment_x = symmetric_sum((dphi_x, inv_s * phi + y1 * dphi_x, y2 * dphi_x,
                                   2.0 * inv_s * y1 * phi + y11 * dphi_x,
                                   inv_s * y2 * phi + y12 * dphi_x, y22 * dphi_x))
        dmoment_y = symmetric_sum((dphi_y, y1 * dphi_y, inv_s * phi + y2 * dphi_y,
                                   y11 * dphi_y, inv_s * y1 * phi + y12 * dphi_y,
                                   2.0 * inv_s * y2 * phi + y22 * dphi_y))
        dm_b = np.stack([np.einsum("nij,nj->ni", dm, correction)
                         for dm in (dmoment_x, dmoment_y)], axis=2)
        dcorrection = -np.linalg.solve(moment, dm_b)[p_idx]  # (pairs, 3, 2)
        grads = []
        for k, dphi in ((0, dphi_x), (1, dphi_y)):
            db_h = dcorrection[:, 0, k] + dcorrection[:, 1, k] * y1 + dcorrection[:, 2, k] * y2
            # (d_k b)^T H_I phi_I + b^T (d_k H_I) phi_I + b^T H_I d_k phi_I
            grads.append(db_h * phi + b_pair[:, 1 + k] * inv_s * phi + bh * dphi)
        return indptr, i_idx, values, grads


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # a symmetric 3x3's distinct entries


def _condition_bound(moment: np.ndarray) -> np.ndarray:
    """An upper bound of the 2-norm condition numbers of (n, 3, 3) matrices without an SVD:
    the Frobenius one, ||M||_F ||M^-1||_F >= cond_2(M), with M^-1 = adj(M) / det(M) (inf
    where det M = 0). Much cheaper than ``np.linalg.cond``."""
    a = moment
    adj = np.empty_like(a)  # adj[i, j] = cofactor C[j, i]
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            adj[:, j, i] = a[:, i1, j1] * a[:, i2, j2] - a[:, i1, j2] * a[:, i2, j1]
    det = np.einsum("nj,nj->n", a[:, 0, :], adj[:, :, 0])
    norm = np.sqrt(np.einsum("nij,nij->n", a, a))
    norm_adj = np.sqrt(np.einsum("nij,nij->n", adj, adj))
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = norm * norm_adj / np.abs(det)
    return np.where(np.isfinite(bound), bound, np.inf)
