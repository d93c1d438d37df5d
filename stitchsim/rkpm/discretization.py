"""The discretised tissue: particles, SCNI cells, essential boundary conditions, assembly.

Unknowns. u(X) = sum_I N_I(X) d_I with RK shape functions N_I (``shape.py``).
RK shape functions do not interpolate (N_I(X_J) != delta_IJ), so zeroing the
coefficients d_I of edge particles does *not* clamp the edge.

Essential boundary conditions: the transformation (collocation) method. For
the set B of particles on clamped or prescribed edges, u(X_B) = g_B is
imposed exactly at those particles,

    sum_J N_J(X_Bi) d_J = g_Bi   =>   d_B = C_BB^{-1} (g_B - C_BF d_F),

with C_BJ = N_J(X_B). The free coefficients d_F are the unknowns and
d = T d_F + d_g with T = [I; R], R = -C_BB^{-1} C_BF. T is the same for both
displacement components. R is dense in the few free particles within one
kernel radius of the edge (``near``), so the reduced stiffness T^T K T is
computed as K_FF + K_FB R + R^T K_BF + R^T K_BB R with small dense products:
no saddle point.

Variational consistency on the fixed edges. The test functions T^T N vanish at
the fixed particles but not between them, so the weak form keeps the boundary
term - int_{Gamma_g} v . P N dGamma. Without it a linear field is *not*
reproduced on a jittered patch. In SCNI the
term is exactly the Gamma_g part of the cells' boundary integrals, so it is
included by giving the *test* functions the smoothed gradient without the
Gauss points on Gamma_g (a Petrov-Galerkin SCNI): sum_c A_c grad~^test N_J
then equals the boundary integral over the free and loaded edges only, and the
linear patch test passes to round-off. The price: K is non-symmetric in the
cells along a fixed edge (``symmetric`` says whether this model's K is).

Assembly. SCNI (``integration.py``) gives one integration point per particle,
the smoothed gradients g_cJ. Per cell c:

    grad u_c = sum_J d_J (x) g_cJ,  f_int,I = sum_c A_c P_c g_cI,
    K_IaJb   = sum_c A_c g^test_cIK A_c,aKbL g_cJL.

The per-cell supports, the reduced sparsity pattern and the scatter index of
every cell-matrix entry are computed once; a Newton iteration is then a few
sparse mat-vecs, two batched products and one ``np.bincount``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from stitchsim.rkpm.integration import NodalIntegration, nodal_integration, values_on_pattern
from stitchsim.rkpm.material import SaintVenantKirchhoff
from stitchsim.rkpm.shape import RKShapeFunctions

EDGES = ("left", "right", "bottom", "top")


def edge_mask(points: NDArray[np.float64], edge: str, width: float, height: float,
              tol: float) -> NDArray[np.bool_]:
    """Which points lie on a named edge of [0, W] x [0, H].

    Args:
        points: (n, 2) float, reference coordinates, mm.
        edge: one of ``EDGES`` ("left", "right", "bottom", "top").
        width: W, mm.
        height: H, mm.
        tol: distance from the edge that still counts as on it, mm.

    Returns:
        (n,) bool.
    """
    axis, bound = {"left": (0, 0.0), "right": (0, width), "bottom": (1, 0.0),
                   "top": (1, height)}[edge]
    return np.abs(points[:, axis] - bound) <= tol


@dataclass
class Assembly:
    """Reduced internal force and tangent at one state."""

    internal_force: NDArray[np.float64]  # (n_free, 2) N (per mm thickness), T^T f_int
    internal_force_full: NDArray[np.float64]  # (N, 2) f_int before the reduction
    stiffness: sp.csr_matrix | None  # (2 n_free, 2 n_free) T^T K T, N/mm
    strain_energy: float  # N mm
    min_jacobian: float  # smallest det F over the integration cells
    min_jacobian_at: NDArray[np.float64]  # (2,) reference position (mm) of that cell
    #: A_c A[c, i, J, k, L] (N mm per mm thickness: MPa times the cell area), the cells'
    #: first elasticity tensors: the tangent before assembly (``assemble(lazy=True)``;
    #: ``stiffness_from_moduli`` and ``tangent_product`` take it)
    moduli: NDArray[np.float64] | None = None


class Discretization:
    """Precomputed RKPM discretisation of a rectangle with essential boundary conditions.

    Coefficients are (N, 2) arrays (x, y per particle) in the full space and (n_free, 2)
    for the free particles; the reduced tangent acts on the free ones flattened row by row,
    (2 n_free,) interleaved x, y per free particle.

    Args:
        particles: (N, 2) float, reference coordinates, mm.
        width: W of the body [0, W] x [0, H], mm.
        height: H of the body, mm.
        dilation: kernel half-width a, mm: a scalar or (N,) one per particle.
        material: the tissue's SaintVenantKirchhoff.
        fixed_edges: {edge: g} where g maps reference points (n, 2) mm to the prescribed
            displacement (n, 2) mm at full load (zero for a clamp).
        stabilization: alpha of the sub-cell stabilisation (modified SCNI, Puso et al.
            2008), dimensionless:
            Pi_stab = alpha mu / 2 sum_k A_k |grad~_k u - grad~_c u|^2 over the sub-cells k
            (triangles node - edge) of each cell c. It vanishes for linear fields (patch
            test and rigid motions untouched) and suppresses the oscillating modes that
            nodal integration alone leaves almost free. A constant matrix: computed once.
        foundations: {edge: k}, a frictionless elastic support on the displacement
            component normal to the edge, spring stiffness k in N/mm per mm^2 of edge
            (``_foundation_matrix``); None: none.

    Attributes:
        fixed: (B,) int, indices of the particles on fixed edges.
        free: (n_free,) int, indices of the other particles.
        n_free: number of free particles.
        symmetric: whether K is symmetric (no fixed edge; see the module docstring).
        has_prescribed_motion: whether some fixed edge prescribes a non-zero displacement.

    Raises:
        ValueError: fewer than 2 particles lie on a fixed edge.
    """

    def __init__(
        self,
        particles: NDArray[np.float64],
        width: float,
        height: float,
        dilation: float | NDArray[np.float64],
        material: SaintVenantKirchhoff,
        fixed_edges: dict[str, Callable[[np.ndarray], np.ndarray]],
        stabilization: float = 0.0,
        foundations: dict[str, float] | None = None,
    ):
        self.particles = np.ascontiguousarray(particles, dtype=float)
        self.width, self.height = float(width), float(height)
        self.material = material
        self.shape = RKShapeFunctions(self.particles, dilation)
        self.integration: NodalIntegration = nodal_integration(self.shape, width, height)
        n = len(self.particles)
        tol = 1e-9 * max(width, height)

        # --- essential boundary: constrained particles B, prescribed values g_B
        is_fixed = np.zeros(n, dtype=bool)
        prescribed = np.zeros((n, 2))
        for edge, g in fixed_edges.items():
            on_edge = edge_mask(self.particles, edge, width, height, tol)
            if on_edge.sum() < 2:
                raise ValueError(f"fewer than 2 particles lie on the fixed edge {edge!r}")
            prescribed[on_edge] = np.asarray(g(self.particles[on_edge]), dtype=float)
            is_fixed |= on_edge
        self.fixed = np.flatnonzero(is_fixed)
        self.free = np.flatnonzero(~is_fixed)
        self.n_free = len(self.free)
        free_index = np.full(n, -1)
        free_index[self.free] = np.arange(self.n_free)
        self._free_index = free_index
        k = len(self.fixed)
        if k:
            collocation = self.shape.evaluate(self.particles[self.fixed]).values  # (k, N)
            c_bb = collocation[:, self.fixed].toarray()
            c_bf = collocation[:, self.free].tocsc()
            near = np.flatnonzero(np.diff(c_bf.indptr) > 0)  # free particles touching B
            c_bb_inv = np.linalg.inv(c_bb)
            self._c_bb_inv = c_bb_inv
            self._near = near  # indices into the free numbering
            self._r = -c_bb_inv @ c_bf[:, near].toarray()  # (k, n_near)
            self._g_coeff = c_bb_inv @ prescribed[self.fixed]  # d_B at full load, g part
        else:
            self._near = np.zeros(0, dtype=np.int64)
            self._r = np.zeros((0, 0))
            self._g_coeff = np.zeros((0, 2))
            self._c_bb_inv = np.zeros((0, 0))
        self.has_prescribed_motion = bool(np.any(self._g_coeff != 0.0))

        # --- trial and test gradients (test: without the Gauss points on fixed edges)
        gx, gy = self.integration.grad_x, self.integration.grad_y
        sides = [EDGES.index(e) for e in fixed_edges]
        self.symmetric = not sides
        on_fixed = np.isin(self.integration.gauss_edge, sides)
        self._gamma_g_points = self.integration.gauss_points[on_fixed]
        self._gamma_g_cell = self.integration.gauss_cell[on_fixed]
        self._gamma_g_weight_normal = self.integration.gauss_weight_normal[on_fixed]
        if sides:
            bx, by = self.integration.boundary_part(sides)
            tx, ty = (gx - bx).tocsr(), (gy - by).tocsr()
            pattern = (abs(gx) + abs(gy) + abs(tx) + abs(ty)).tocsr()
            pattern.sort_indices()
            gx, gy, tx, ty = (values_on_pattern(m, pattern) for m in (gx, gy, tx, ty))
        else:
            tx, ty = gx, gy
        self._grad_trial = (gx, gy)
        # Cells grouped by support size into buckets, each padded to its own width, so a few
        # large supports (at a refinement interface, next to the clamp) do not pad them all.
        counts = np.diff(gx.indptr)
        self.support_width = int(counts.max())
        slot = np.arange(gx.nnz) - np.repeat(gx.indptr[:-1], counts)
        widths = sorted({w for w in (9, 16, 25, 36) if w < self.support_width}
                        | {self.support_width})
        bucket_of_cell = np.searchsorted(widths, counts)
        self._buckets: list[dict[str, np.ndarray]] = []
        for b, width in enumerate(widths):
            cells = np.flatnonzero(bucket_of_cell == b)
            if len(cells) == 0:
                continue
            local = np.full(n, -1)
            local[cells] = np.arange(len(cells))
            entry = np.isin(np.repeat(np.arange(n), counts), cells)
            row = local[np.repeat(np.arange(n), counts)[entry]]
            col_slot = slot[entry]
            support = np.full((len(cells), width), -1)
            support[row, col_slot] = gx.indices[entry]
            grad = np.zeros((len(cells), width, 2))
            grad[row, col_slot, 0] = gx.data[entry]
            grad[row, col_slot, 1] = gy.data[entry]
            grad_test = np.zeros((len(cells), width, 2))
            grad_test[row, col_slot, 0] = tx.data[entry]
            grad_test[row, col_slot, 1] = ty.data[entry]
            self._buckets.append({"cells": cells, "support": support, "grad": grad,
                                  "grad_test": grad_test})
        # [G_test,x^T G_test,y^T] (N, 2 cells): f_a = this @ [P_a0; P_a1]
        self._test_t = sp.hstack([tx.T, ty.T], format="csr")
        self.stabilization = float(stabilization)
        # constant quadratic terms: (particle-level matrix, displacement components it acts on)
        self._constant_terms: list[tuple[sp.csr_matrix, tuple[int, ...]]] = []
        if stabilization > 0:
            self._constant_terms.append((self._stabilization_matrix(), (0, 1)))
        for edge, stiffness in (foundations or {}).items():
            self._constant_terms.append(self._foundation_matrix(edge, stiffness))
        self._build_pattern()
        self._product_operators = None  # built at the first ``tangent_product``
        self._moduli_by_cell: tuple[np.ndarray, np.ndarray] | None = None  # (A, A^T)

    def _stabilization_matrix(self) -> sp.csr_matrix:
        """alpha mu sum_k A_k (D_k^T D_k) per displacement component, particle level (N, N)."""
        ni = self.integration
        cell_rows = sp.csr_matrix((np.ones(len(ni.sub_cell)), (np.arange(len(ni.sub_cell)),
                                                               ni.sub_cell)),
                                  shape=(len(ni.sub_cell), len(self.particles)))
        weights = sp.diags(self.stabilization * self.material.mu * ni.sub_areas)
        out = None
        for sub, cell in ((ni.sub_grad_x, self._grad_trial[0]), (ni.sub_grad_y,
                                                                 self._grad_trial[1])):
            diff = (sub - cell_rows @ cell).tocsr()
            term = (diff.T @ weights @ diff).tocsr()
            out = term if out is None else out + term
        out.sum_duplicates()
        return out.tocsr()

    def _foundation_matrix(self, edge: str, stiffness: float
                           ) -> tuple[sp.csr_matrix, tuple[int, ...]]:
        """k int_edge N_I N_J dGamma on the displacement component normal to the edge: a
        frictionless elastic support (spring stiffness k, N/mm per mm^2 of edge)."""
        from stitchsim.rkpm.integration import gauss_1d

        along = 0 if edge in ("top", "bottom") else 1
        length = self.width if along == 0 else self.height
        fixed_coord = {"left": 0.0, "right": self.width, "bottom": 0.0, "top": self.height}[edge]
        h = float(self.shape.dilation.min())
        n_pieces = max(1, int(np.ceil(length / (h / 4))))
        t, w = gauss_1d(3)
        edges = np.linspace(0.0, length, n_pieces + 1)
        s = (edges[:-1, None] + t[None, :] * np.diff(edges)[:, None]).ravel()
        ws = (np.diff(edges)[:, None] * w[None, :]).ravel()
        pts = np.zeros((len(s), 2))
        pts[:, along] = s
        pts[:, 1 - along] = fixed_coord
        values = self.shape.evaluate(pts).values
        matrix = (values.T @ sp.diags(stiffness * ws) @ values).tocsr()
        return matrix, (1 - along,)

    def _constant_energy(self, d_full: np.ndarray) -> float:
        return sum(0.5 * float(d_full[:, a] @ (m @ d_full[:, a]))
                   for m, comps in self._constant_terms for a in comps)

    def _add_constant_force(self, f_full: np.ndarray, d_full: np.ndarray) -> float:
        """f_a += M d_a for each constant term; returns their energy sum 1/2 d_a . M d_a."""
        energy = 0.0
        for m, comps in self._constant_terms:
            for a in comps:
                d_a = np.ascontiguousarray(d_full[:, a])
                force = m @ d_a
                f_full[:, a] += force
                energy += 0.5 * float(d_a @ force)
        return energy

    def _test_product(self, P: np.ndarray) -> np.ndarray:
        """sum_c P_c g^test_cI (N, 2) for stresses P (cells, 2, 2) [c, a, K], one component
        at a time (a CSR product with a contiguous vector is faster than with (n, 2))."""
        by_component = np.ascontiguousarray(P.transpose(1, 2, 0)).reshape(2, -1)  # a; K c
        f = np.empty((self._test_t.shape[0], 2))
        for a in range(2):
            f[:, a] = self._test_t @ by_component[a]
        return f

    def _transformation(self) -> sp.csr_matrix:
        """T (N, n_free) at particle level: d = T d_F (same for both components)."""
        n = len(self.particles)
        rows = [self.free]
        cols = [np.arange(self.n_free)]
        vals = [np.ones(self.n_free)]
        if len(self.fixed):
            rr, cc = np.meshgrid(self.fixed, self._near, indexing="ij")
            rows.append(rr.ravel())
            cols.append(cc.ravel())
            vals.append(self._r.ravel())
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))),
                             shape=(n, self.n_free))

    # ------------------------------------------------------------------ pattern
    def _build_pattern(self) -> None:
        """Reduced sparsity pattern and the scatter index of each cell-matrix entry."""
        fixed_index = np.full(len(self.particles), -1)
        fixed_index[self.fixed] = np.arange(len(self.fixed))
        k = len(self.fixed)
        n_dof = 2 * self.n_free
        cell_rows, cell_cols, cell_fnear = [], [], []
        for bucket in self._buckets:
            sup = bucket["support"]
            fidx = np.where(sup >= 0, self._free_index[np.maximum(sup, 0)], -2)
            bidx = np.where(sup >= 0, fixed_index[np.maximum(sup, 0)], -1)
            bucket["fidx"], bucket["bidx"] = fidx, bidx
            # particle-pair classes per cell: (c, i, j)
            fi = fidx[:, :, None]
            fj = fidx[:, None, :]
            ff = (fi >= 0) & (fj >= 0)
            fb = (fi >= 0) & (bidx[:, None, :] >= 0)
            cell_rows.append(np.broadcast_to(fi, ff.shape)[ff])
            cell_cols.append(np.broadcast_to(fj, ff.shape)[ff])
            cell_fnear.append(np.broadcast_to(fi, fb.shape)[fb])

        # Particle pairs that share the support of some point (|X_I - X_J|_inf < 2a): point
        # functionals (needle constraints, their Hessians) couple them, so the pattern holds
        # them too and never changes during a simulation.
        # (supports are open squares: strictly closer than a_I + a_J)
        pairs = self.shape.overlapping_pairs()
        pi = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(len(self.particles))])
        pj = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(len(self.particles))])
        pfi, pfj, pbj = self._free_index[pi], self._free_index[pj], fixed_index[pj]
        point_ff = (pfi >= 0) & (pfj >= 0)

        # free rows coupled with fixed particles ("fnear"), in free numbering
        fnear = np.unique(np.concatenate(cell_fnear + [pfi[(pfi >= 0) & (pbj >= 0)]]))
        fnear_pos = np.full(self.n_free, -1)
        fnear_pos[fnear] = np.arange(len(fnear))
        self._fnear = fnear
        near = self._near

        # pattern: ff pairs + (fnear x near) + (near x fnear) + (near x near)
        rows_p = cell_rows + [pfi[point_ff]]
        cols_p = cell_cols + [pfj[point_ff]]
        constant_red = []
        if self._constant_terms:
            T = self._transformation()
            for m, comps in self._constant_terms:
                red = (T.T @ m @ T).tocoo()
                constant_red.append((red, comps))
                rows_p.append(red.row)
                cols_p.append(red.col)
        if k:
            fr, nc = np.meshgrid(fnear, near, indexing="ij")
            rows_p += [fr.ravel(), nc.ravel()]
            cols_p += [nc.ravel(), fr.ravel()]
            nr, nc2 = np.meshgrid(near, near, indexing="ij")
            rows_p.append(nr.ravel())
            cols_p.append(nc2.ravel())
        prow = np.concatenate(rows_p)
        pcol = np.concatenate(cols_p)
        pair_key = _sorted_unique(prow * self.n_free + pcol)
        prow, pcol = pair_key // self.n_free, pair_key % self.n_free
        # expand particle pairs to 2x2 dof blocks
        a = np.array([0, 0, 1, 1])
        b = np.array([0, 1, 0, 1])
        drow = (2 * prow[:, None] + a).ravel()
        dcol = (2 * pcol[:, None] + b).ravel()
        pattern = sp.csr_matrix((np.ones(len(drow)), (drow, dcol)), shape=(n_dof, n_dof))
        pattern.sort_indices()
        # int32 so that SciPy wraps (never copies) them: the solver keys its reuse of the
        # symbolic factorisation on the identity of the index array
        self._pattern_indptr = pattern.indptr.astype(np.int32)
        self._pattern_indices = pattern.indices.astype(np.int32)
        self._nnz = pattern.nnz
        key_pattern = np.repeat(np.arange(n_dof), np.diff(pattern.indptr)) * n_dof + pattern.indices

        self._key_pattern = key_pattern
        locate = self.locate

        # scatter targets for every cell-matrix entry, laid out as (c, i, a, b, j)
        n_fb = 2 * len(fnear) * 2 * k
        off_fb = self._nnz
        off_bf = off_fb + n_fb
        off_bb = off_bf + n_fb
        dump = off_bb + (2 * k) ** 2
        self._split = (off_fb, off_bf, off_bb, dump)
        a5 = np.arange(2)[None, None, :, None, None]
        b5 = np.arange(2)[None, None, None, :, None]
        row_length = np.diff(self._pattern_indptr)[0::2]  # of dof rows 2p and 2p + 1 alike
        for bucket in self._buckets:
            fidx, bidx = bucket["fidx"], bucket["bidx"]
            n_cells, width = fidx.shape
            shape5 = (n_cells, width, 2, 2, width)
            fi5 = np.broadcast_to(fidx[:, :, None, None, None], shape5)
            fj5 = np.broadcast_to(fidx[:, None, None, None, :], shape5)
            bi5 = np.broadcast_to(bidx[:, :, None, None, None], shape5)
            bj5 = np.broadcast_to(bidx[:, None, None, None, :], shape5)
            # free-free: the pattern holds whole 2x2 blocks with sorted columns, so entry
            # (2p + a, 2q + b) lies at that of (2p, 2q) + a * (row 2p's length) + b: one
            # search per particle pair, not per dof pair
            ff = (fidx[:, :, None] >= 0) & (fidx[:, None, :] >= 0)
            first = np.zeros(ff.shape, dtype=np.int64)
            fi3 = np.broadcast_to(fidx[:, :, None], ff.shape)[ff]
            first[ff] = locate(2 * fi3, 2 * np.broadcast_to(fidx[:, None, :], ff.shape)[ff])
            length = row_length[np.maximum(fidx, 0)][:, :, None, None, None]
            target = np.where(ff[:, :, None, None, :],
                              first[:, :, None, None, :] + a5 * length + b5, dump)
            if k:
                a_5, b_5 = (np.broadcast_to(v, shape5) for v in (a5, b5))
                m = (fi5 >= 0) & (bj5 >= 0)
                target[m] = off_fb + (2 * fnear_pos[fi5[m]] + a_5[m]) * (2 * k) + (
                    2 * bj5[m] + b_5[m])
                m = (bi5 >= 0) & (fj5 >= 0)
                target[m] = off_bf + (2 * bi5[m] + a_5[m]) * (2 * len(fnear)) + (
                    2 * fnear_pos[fj5[m]] + b_5[m])
                m = (bi5 >= 0) & (bj5 >= 0)
                target[m] = off_bb + (2 * bi5[m] + a_5[m]) * (2 * k) + 2 * bj5[m] + b_5[m]
            bucket["target"] = target.ravel().astype(np.int32 if dump < 2**31 - 1 else np.int64)
            del bucket["fidx"], bucket["bidx"]

        self._const_pos = np.concatenate(
            [locate(2 * red.row + a, 2 * red.col + a) for red, comps in constant_red
             for a in comps] or [np.zeros(0, dtype=np.int64)])
        self._const_val = np.concatenate(
            [red.data for red, comps in constant_red for a in comps] or [np.zeros(0)])
        if k:
            # R expanded to dofs: Rhat[2b + a, 2n + a] = R[b, n]
            rhat = np.zeros((2 * k, 2 * len(near)))
            rhat[0::2, 0::2] = self._r
            rhat[1::2, 1::2] = self._r
            self._rhat = rhat
            fr_dof = (2 * fnear[:, None] + np.arange(2)).ravel()
            nc_dof = (2 * near[:, None] + np.arange(2)).ravel()
            rr, cc = np.meshgrid(fr_dof, nc_dof, indexing="ij")
            self._idx_y = locate(rr.ravel(), cc.ravel())
            self._idx_yt = locate(cc.T.ravel(), rr.T.ravel())
            r2, c2 = np.meshgrid(nc_dof, nc_dof, indexing="ij")
            self._idx_z = locate(r2.ravel(), c2.ravel())

    def _search_pattern(self, rows: np.ndarray, cols: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """(positions in the sorted pattern keys, whether each entry is there)."""
        n_dof = 2 * self.n_free
        # int64: with int32 index arrays row * n_dof overflows above 46 340 dofs
        keys = np.asarray(rows, dtype=np.int64) * n_dof + np.asarray(cols, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self._key_pattern, keys), len(self._key_pattern) - 1)
        return pos, self._key_pattern[pos] == keys

    def in_pattern(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Which dof entries (rows, cols) lie in the reduced stiffness's sparsity pattern.

        Args:
            rows: (m,) int, reduced dof rows (2 p + a).
            cols: (m,) int, reduced dof columns.

        Returns:
            (m,) bool.
        """
        return self._search_pattern(rows, cols)[1]

    def locate(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Positions in the reduced stiffness's data array of dof entries (rows, cols).

        Args:
            rows: (m,) int, reduced dof rows (2 p + a for free particle p, component a).
            cols: (m,) int, reduced dof columns, likewise.

        Returns:
            (m,) int positions in ``K.data``.

        Raises:
            ValueError: an entry lies outside the sparsity pattern.
        """
        pos, found = self._search_pattern(rows, cols)
        if not np.all(found):
            raise ValueError("entries outside the stiffness sparsity pattern")
        return pos

    # --------------------------------------------------------------- transforms
    def expand(self, d_free: NDArray[np.float64], load_factor: float = 1.0) -> np.ndarray:
        """Full coefficients from the free ones: d = T d_F + d_g.

        Args:
            d_free: (n_free, 2) float, free coefficients d_F, mm.
            load_factor: factor on the prescribed part d_g (dimensionless; 1: full load).

        Returns:
            (N, 2) float, all coefficients d, mm.
        """
        d = np.zeros((len(self.particles), 2))
        d[self.free] = d_free
        if len(self.fixed):
            d[self.fixed] = self._r @ d_free[self._near] + load_factor * self._g_coeff
        return d

    def reduce(self, v_full: NDArray[np.float64]) -> np.ndarray:
        """T^T v for a full-space nodal vector.

        Args:
            v_full: (N, 2) float (e.g. forces, N per mm thickness).

        Returns:
            (n_free, 2) float, in the units of ``v_full``.
        """
        out = v_full[self.free].copy()
        if len(self.fixed):
            out[self._near] += self._r.T @ v_full[self.fixed]
        return out

    def reduce_rows(self, values: sp.csr_matrix) -> sp.csr_matrix:
        """Row functionals on d re-expressed on the free unknowns: values @ T.

        Args:
            values: (m, N) sparse, functionals on the particles' coefficients (the same
                for both components, e.g. shape function rows).

        Returns:
            (m, n_free) CSR.
        """
        values = values.tocsr()
        out = values[:, self.free]
        if len(self.fixed):
            vb = values[:, self.fixed]
            if vb.nnz:
                extra = sp.csr_matrix(vb @ self._r)
                extra = sp.csr_matrix(
                    (extra.data, self._near[extra.indices], extra.indptr),
                    shape=(values.shape[0], self.n_free),
                )
                out = out + extra
        return out.tocsr()

    def support_reactions(self, d_full: NDArray[np.float64], residual_full: NDArray[np.float64]
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Forces the fixed edges apply to the body.

        Two parts: the boundary traction P N on Gamma_g at its SCNI Gauss points (the
        Petrov-Galerkin term), and point forces rho at the fixed particles from the
        collocation constraints: T^T r = 0 means r = f_int - f_ext = C^T rho for the
        collocation matrix C_iJ = N_J(X_Bi), so rho = C_BB^{-T} r_B. Their sum balances
        the applied loads exactly.

        Args:
            d_full: (N, 2) float, all coefficients d, mm.
            residual_full: (N, 2) float, r = f_int - f_ext in the full space, N per mm
                thickness.

        Returns:
            (points, forces): (p, 2) float reference points, mm (the Gauss points on
            Gamma_g, then the fixed particles), and (p, 2) float forces there, N per mm
            thickness.
        """
        _, _, P = self.material.stress(self.displacement_gradient(d_full))
        traction = np.einsum("gij,gj->gi", P[self._gamma_g_cell], self._gamma_g_weight_normal)
        rho = self._c_bb_inv.T @ residual_full[self.fixed]
        return (np.vstack([self._gamma_g_points, self.particles[self.fixed]]),
                np.vstack([traction, rho]))

    # ---------------------------------------------------------------- physics
    def displacement_gradient(self, d_full: NDArray[np.float64]) -> np.ndarray:
        """Smoothed grad_X u at every cell: [c, i, J] = du_i/dX_J.

        Args:
            d_full: (N, 2) float, all coefficients d, mm.

        Returns:
            (N, 2, 2) float, dimensionless (one cell per particle).
        """
        grad_u = np.empty((len(self.particles), 2, 2))
        d_by_component = d_full.T.copy()  # contiguous vectors: see ``_test_product``
        for i in range(2):
            for J in range(2):
                grad_u[:, i, J] = self._grad_trial[J] @ d_by_component[i]
        return grad_u

    def smallest_jacobian(self, grad_u: NDArray[np.float64]) -> tuple[float, np.ndarray]:
        """The smallest det F over the cells, F = I + grad_u: an admissible state has it
        > 0. Cheaper than the material's evaluation, so a line search can reject an
        inverted trial state first.

        Args:
            grad_u: (N, 2, 2) float, ``displacement_gradient``, dimensionless.

        Returns:
            (min det F, dimensionless; that cell's particle X, (2,) float, mm).
        """
        jac = ((grad_u[:, 0, 0] + 1.0) * (grad_u[:, 1, 1] + 1.0)
               - grad_u[:, 0, 1] * grad_u[:, 1, 0])
        worst = int(np.argmin(jac))
        return float(jac[worst]), self.particles[worst]

    def smallest_subcell_jacobian(self, d_columns: NDArray[np.float64]
                                  ) -> tuple[float, np.ndarray, int]:
        """The smallest det F_k over the stabilisation's sub-cells k, F_k = I + grad~_k u,
        over several states.

        The nodal integration evaluates F only once per cell, so a state whose cells all
        have det F > 0 may still fold inside a cell, where the sub-cells see it.

        Args:
            d_columns: (N, 2 S) float, mm: the coefficients of S states side by side as
                columns, [d_x, d_y] of state 0, then state 1, ...

        Returns:
            (min det F_k, dimensionless; that sub-cell's cell particle X, (2,) float, mm;
            the index of the state it is in). Without sub-cells: (1.0, the first particle,
            0).

        Raises:
            ValueError: ``d_columns`` is not (N, 2 S).
        """
        ni = self.integration
        if d_columns.ndim != 2 or d_columns.shape[0] != len(self.particles) \
                or d_columns.shape[1] % 2:
            raise ValueError("d_columns must be (particles, 2 * states)")
        if len(ni.sub_cell) == 0:
            return 1.0, self.particles[0], 0
        dx, dy = ni.sub_grad_x @ d_columns, ni.sub_grad_y @ d_columns
        jac = (1.0 + dx[:, 0::2]) * (1.0 + dy[:, 1::2]) - dy[:, 0::2] * dx[:, 1::2]
        jac[ni.sub_areas <= 0.0] = 1.0  # degenerate sub-cells carry no gradient
        sub, state = np.unravel_index(int(np.argmin(jac)), jac.shape)
        return float(jac[sub, state]), self.particles[ni.sub_cell[sub]], int(state)

    def strain_energy(self, d_full: NDArray[np.float64]) -> float:
        """Total strain energy sum_c A_c W_c (plus the constant terms' energy).

        Args:
            d_full: (N, 2) float, all coefficients d, mm.

        Returns:
            The energy, N mm per mm thickness.
        """
        grad_u = self.displacement_gradient(d_full)
        energy = float(self.integration.areas @ self.material.energy_density(grad_u))
        return energy + self._constant_energy(d_full)

    def internal_force_full(self, d_full: NDArray[np.float64]) -> np.ndarray:
        """f_int,I = sum_c A_c P_c g^test_cI in the full space (plus the constant terms).

        Args:
            d_full: (N, 2) float, all coefficients d, mm.

        Returns:
            (N, 2) float, N per mm thickness.
        """
        _, _, P = self.material.stress(self.displacement_gradient(d_full))
        P = P * self.integration.areas[:, None, None]
        f = self._test_product(P)
        self._add_constant_force(f, d_full)
        return f

    def assemble(self, d_full: NDArray[np.float64], tangent: bool = True,
                 lazy: bool = False, grad_u: NDArray[np.float64] | None = None) -> Assembly:
        """Reduced internal force T^T f_int and, optionally, the reduced tangent T^T K T.

        Args:
            d_full: (N, 2) float, all coefficients d, mm.
            tangent: also the tangent (False: ``Assembly.stiffness`` and ``moduli`` None).
            lazy: the tangent is returned as the cells' moduli A_c A (``Assembly.moduli``)
                and not assembled: ``stiffness_from_moduli`` assembles it,
                ``tangent_product`` applies it to a vector without assembling (a Krylov
                solver needs only that).
            grad_u: (N, 2, 2) float, ``displacement_gradient(d_full)`` where the caller has
                it already; None: computed here.

        Returns:
            The ``Assembly`` (forces N per mm thickness, tangent N/mm per mm thickness).
        """
        if grad_u is None:
            grad_u = self.displacement_gradient(d_full)
        F, S, P, W, A = self.material.evaluate(grad_u, tangent)
        jac_info = self.smallest_jacobian(grad_u)
        areas = self.integration.areas
        energy = float(areas @ W)
        Pa = P * areas[:, None, None]
        f_full = self._test_product(Pa)
        if self._constant_terms:
            energy += self._add_constant_force(f_full, d_full)
        f_red = self.reduce(f_full)
        if not tangent:
            return Assembly(f_red, f_full, None, energy, *jac_info)
        A = A * areas[:, None, None, None, None]
        if lazy:
            return Assembly(f_red, f_full, None, energy, *jac_info, moduli=A)
        return Assembly(f_red, f_full, self.stiffness_from_moduli(A), energy, *jac_info,
                        moduli=A)

    def stiffness_from_moduli(self, A: NDArray[np.float64]) -> sp.csr_matrix:
        """The reduced tangent T^T K T from the cells' moduli, on the fixed sparsity pattern:

            K_IaJb = sum_c g^test_cIK (A_c A_c,aKbL) g_cJL   (+ the constant terms).

        Args:
            A: (N, 2, 2, 2, 2) float, the cells' moduli A_c A [c, a, K, b, L]
                (``Assembly.moduli``: MPa times the cell area).

        Returns:
            (2 n_free, 2 n_free) CSR, N/mm per mm thickness, dofs interleaved x, y per free
            particle.
        """
        # T1[c, i, a, b, L] = sum_K Gtest[c,i,K] A[c,a,K,b,L]; K_c[c,i,a,b,j] = T1 . G[c,j,:]
        off_fb, off_bf, off_bb, dump = self._split
        data_all = np.zeros(dump + 1)
        for bucket in self._buckets:
            Ab = A[bucket["cells"]]
            T1 = np.einsum("ciK,caKbL->ciabL", bucket["grad_test"], Ab, optimize=True)
            n_cells, width = bucket["support"].shape
            Kc = np.matmul(T1.reshape(n_cells, width * 4, 2), bucket["grad"].transpose(0, 2, 1))
            data_all += np.bincount(bucket["target"], weights=Kc.ravel(), minlength=dump + 1)
        data = data_all[:off_fb].copy()
        k = len(self.fixed)
        if k:
            n_near_rows = 2 * len(self._fnear)
            k_fb = data_all[off_fb:off_bf].reshape(n_near_rows, 2 * k)
            k_bf = data_all[off_bf:off_bb].reshape(2 * k, n_near_rows)
            k_bb = data_all[off_bb:dump].reshape(2 * k, 2 * k)
            data[self._idx_y] += (k_fb @ self._rhat).ravel()
            data[self._idx_yt] += (self._rhat.T @ k_bf).ravel()
            data[self._idx_z] += (self._rhat.T @ k_bb @ self._rhat).ravel()
        if len(self._const_pos):
            np.add.at(data, self._const_pos, self._const_val)
        n_dof = 2 * self.n_free
        K = sp.csr_matrix((data, self._pattern_indices, self._pattern_indptr),
                          shape=(n_dof, n_dof))
        K.has_sorted_indices = True
        return K

    def tangent_product(self, A: NDArray[np.float64], v_free: NDArray[np.float64]
                        ) -> np.ndarray:
        """(T^T K T) v for free coefficients v (2 n_free,) without assembling K: the
        linearised internal force of the increment v (N per mm thickness), matrix-free,

            grad v_c = sum_J v_J (x) g_cJ,   dP_c = A_c A_c : grad v_c,
            (K v)_I  = sum_c dP_c g^test_cI  (+ the constant terms),

        with v_full = T v (the prescribed part g does not enter an increment). Equals
        ``stiffness_from_moduli(A) @ v`` to round-off at the cost of a residual.

        Args:
            A: (N, 2, 2, 2, 2) float, the cells' moduli (``Assembly.moduli``).
            v_free: (2 n_free,) float, mm, interleaved x, y per free particle.

        Returns:
            (2 n_free,) float, N per mm thickness, interleaved likewise.
        """
        if self._product_operators is None:
            self._product_operators = self._build_product_operators()
        grad_op, test_op, constant = self._product_operators
        n = len(self.particles)
        # one component at a time, each a contiguous vector: SciPy's product of a CSR matrix
        # and an (n, 2) array is 2-5x slower than two single-vector products
        v = np.asarray(v_free, dtype=float).reshape(-1, 2).T.copy()  # (2, n_free): b, J
        grad_v = np.empty((2, 2 * n))
        for b in range(2):
            grad_v[b] = grad_op @ v[b]  # rows L n + c: d v_b / dX_L at cell c
        if self._moduli_by_cell is None or self._moduli_by_cell[0] is not A:
            # A as (a K, b L, c), kept for the products with the same A: 4x faster sums
            self._moduli_by_cell = (A, np.ascontiguousarray(A.reshape(n, 4, 4).transpose(1, 2, 0)))
        # dP[a K, c] = sum_{b L} A[c, a K, b L] grad_v[b L, c]
        dP = np.einsum("ijc,jc->ic", self._moduli_by_cell[1], grad_v.reshape(4, n))
        out = np.empty_like(v)
        for a in range(2):
            out[a] = test_op @ dP[2 * a:2 * a + 2].ravel()  # rows K n + c
        for matrix, comps in constant:
            for a in comps:
                out[a] += matrix @ v[a]
        return out.T.ravel()

    def _build_product_operators(self):
        """(G T (2N, n_free): trial gradients of free coefficients, x then y rows; T^T
        G_test^T (n_free, 2N); the constant terms T^T M T on their components)."""
        T = self._transformation()
        grad_op = sp.vstack([self._grad_trial[0] @ T, self._grad_trial[1] @ T]).tocsr()
        test_op = (T.T @ self._test_t).tocsr()
        constant = [((T.T @ m @ T).tocsr(), comps) for m, comps in self._constant_terms]
        return grad_op, test_op, constant

    # ------------------------------------------------------------- evaluation
    def evaluate(self, points: NDArray[np.float64], d_full: NDArray[np.float64],
                 gradients: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """The displacement u at reference points and, optionally, F there.

        Args:
            points: (n, 2) float, reference points, mm.
            d_full: (N, 2) float, all coefficients d, mm.
            gradients: also F = I + grad_X u.

        Returns:
            (u, F): (n, 2) float, mm, and (n, 2, 2) float, dimensionless (None without
            ``gradients``).
        """
        u, grad_u = self.shape.interpolate(points, d_full, gradients=gradients)
        if grad_u is None:
            return u, None
        return u, grad_u + np.eye(2)


def _sorted_unique(keys: np.ndarray) -> np.ndarray:
    """``np.unique(keys)`` for integer keys by one sort (faster here than NumPy 2's
    hash-based unique)."""
    keys = np.sort(keys)
    return keys[np.concatenate([[True], keys[1:] != keys[:-1]])] if len(keys) else keys
