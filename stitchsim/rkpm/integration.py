"""Stabilized conforming nodal integration (SCNI, Chen et al. 2001) on a rectangle.

Each particle I owns its Voronoi cell Omega_I, clipped to the body [0, W] x [0, H].
Strains are evaluated at the particles with the *smoothed* gradient

    grad~ N_J(X_I) = 1 / A_I  \\int_{Omega_I} grad N_J dOmega
                   = 1 / A_I  \\oint_{d Omega_I} N_J n dGamma          (divergence theorem)

and the weak form is integrated as sum_I A_I (.)(X_I). The boundary integral is
computed with Gauss points on each straight cell edge. Because the cells tile
the body and every interior edge is integrated from both sides with the same
points, sum_I A_I grad~ N_J = \\oint_{d Omega} N_J n: the integration
constraint (divergence consistency) holds exactly, which is what makes a
linear-basis RK method pass the linear patch test. Plain Gauss quadrature on
background cells does not satisfy it, which is why it misses the patch test.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import Voronoi, cKDTree

from stitchsim.rkpm.shape import RKShapeFunctions

# Gauss-Legendre points on [0, 1] and weights (summing to 1).
_GAUSS_1D = {
    1: (np.array([0.5]), np.array([1.0])),
    2: (0.5 + np.array([-0.5, 0.5]) / np.sqrt(3.0), np.array([0.5, 0.5])),
    3: (
        0.5 + np.array([-0.5, 0.0, 0.5]) * np.sqrt(3.0 / 5.0),
        np.array([5.0, 8.0, 5.0]) / 18.0,
    ),
}


def gauss_1d(order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Legendre abscissae on [0, 1] and weights summing to 1.

    Args:
        order: number of points, 1, 2 or 3.

    Returns:
        (abscissae, weights): two (order,) float arrays, dimensionless.
    """
    return _GAUSS_1D[order]


@dataclass(frozen=True)
class NodalIntegration:
    """SCNI data: one integration point per particle (its Voronoi cell).

    Attributes:
        areas: (N,) float, cell areas A_I, mm^2, summing to W * H.
        grad_x: (N, N) CSR smoothed gradients d/dX, row I = cell I, column J = particle J,
            1/mm.
        grad_y: (N, N) CSR smoothed gradients d/dY, likewise, 1/mm.
        polygons: the clipped cells as (m_i, 2) float vertex arrays, counter-clockwise, mm.
        edge_weights_x: (N, n_gp) CSR cell-boundary quadrature weights w L n_x / A, 1/mm.
        edge_weights_y: (N, n_gp) CSR, likewise with n_y, 1/mm.
        edge_values: (n_gp, N) CSR shape functions at the cell-boundary Gauss points,
            dimensionless.
        gauss_edge: (n_gp,) int, which side of the body a Gauss point lies on (index into
            ``discretization.EDGES``: left, right, bottom, top), -1 for interior cell edges.
        gauss_points: (n_gp, 2) float, the cell-boundary Gauss points, mm.
        gauss_cell: (n_gp,) int, the cell each belongs to.
        gauss_weight_normal: (n_gp, 2) float, w L n, mm.
        sub_areas: (n_sub,) float, areas of the sub-cells (triangles node - edge of each
            cell), mm^2; 0 for a degenerate one.
        sub_cell: (n_sub,) int, the cell of each sub-cell.
        sub_grad_x: (n_sub, N) CSR smoothed gradients d/dX over the sub-cells, 1/mm (for the
            stabilisation).
        sub_grad_y: (n_sub, N) CSR, likewise d/dY, 1/mm.
    """

    areas: NDArray[np.float64]
    grad_x: sp.csr_matrix
    grad_y: sp.csr_matrix
    polygons: list[NDArray[np.float64]]
    edge_weights_x: sp.csr_matrix
    edge_weights_y: sp.csr_matrix
    edge_values: sp.csr_matrix
    gauss_edge: NDArray[np.int64]
    gauss_points: NDArray[np.float64]
    gauss_cell: NDArray[np.int64]
    gauss_weight_normal: NDArray[np.float64]
    sub_areas: NDArray[np.float64]
    sub_cell: NDArray[np.int64]
    sub_grad_x: sp.csr_matrix
    sub_grad_y: sp.csr_matrix

    def boundary_part(self, sides: list[int]) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """The contribution of the Gauss points on the given body sides to grad_x, grad_y.

        Args:
            sides: indices into ``discretization.EDGES``.

        Returns:
            (d/dX part, d/dY part): two (N, N) CSR matrices, 1/mm.
        """
        keep = np.isin(self.gauss_edge, sides).astype(float)
        mask = sp.diags(keep)
        return ((self.edge_weights_x @ mask @ self.edge_values).tocsr(),
                (self.edge_weights_y @ mask @ self.edge_values).tocsr())


def _clip_to_rectangle(poly: NDArray[np.float64], width: float, height: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex polygon to [0, W] x [0, H]."""
    # (axis, bound, keep_if_less)
    for axis, bound, keep_less in ((0, 0.0, False), (0, width, True), (1, 0.0, False),
                                   (1, height, True)):
        if len(poly) == 0:
            break
        s = poly[:, axis] - bound
        inside = s <= 0 if keep_less else s >= 0
        out = []
        m = len(poly)
        for k in range(m):
            cur, nxt = poly[k], poly[(k + 1) % m]
            cur_in, nxt_in = inside[k], inside[(k + 1) % m]
            if cur_in:
                out.append(cur)
            if cur_in != nxt_in:
                t = s[k] / (s[k] - s[(k + 1) % m])
                out.append(cur + t * (nxt - cur))
        poly = np.array(out) if out else np.zeros((0, 2))
    return poly


def voronoi_cells(
    particles: NDArray[np.float64], width: float, height: float
) -> list[NDArray[np.float64]]:
    """Voronoi cells of the particles clipped to the rectangle, as CCW vertex arrays.

    Particles within 4 nearest-neighbour gaps of an edge are mirrored across it (a
    mirror point never takes territory inside the rectangle from its original; one
    farther off is no Voronoi neighbour of a cell that reaches the edge) and four far
    sentinels bound every region; cells that poke out are clipped exactly.

    Args:
        particles: (N, 2) float, mm.
        width: W of the rectangle [0, W] x [0, H], mm.
        height: H, mm.

    Returns:
        N arrays (m_i, 2) float, the cells' vertices, counter-clockwise, mm.
    """
    tol = 1e-9 * max(width, height)
    # only particles near an edge are mirrored across it: a cell is decided by its
    # Voronoi neighbours, within a few spacings (4 x the largest nearest-neighbour gap)
    gap, _ = cKDTree(particles).query(particles, k=2)
    reach = 4.0 * float(gap[:, 1].max())
    mirrors = []
    for axis, bound in ((0, 0.0), (0, width), (1, 0.0), (1, height)):
        distance = np.abs(particles[:, axis] - bound)
        off_edge = (distance > tol) & (distance < reach)
        m = particles[off_edge].copy()
        m[:, axis] = 2 * bound - m[:, axis]
        mirrors.append(m)
    span = 10.0 * max(width, height)
    sentinels = np.array([[-span, -span], [span + width, -span], [-span, span + height],
                          [span + width, span + height]])
    vor = Voronoi(np.vstack([particles, *mirrors, sentinels]))
    n = len(particles)
    # all cells at once: flat vertex lists, per-cell centres (vertex means) and the
    # vertices sorted by angle about them (a stable sort: ties keep Qhull's order)
    regions = [vor.regions[r] for r in vor.point_region[:n]]
    flat = np.fromiter(itertools.chain.from_iterable(regions), dtype=np.int64)
    cell = np.repeat(np.arange(n), [len(r) for r in regions])
    unbounded = np.zeros(n, dtype=bool)
    unbounded[cell[flat < 0]] = True
    cell, flat = cell[flat >= 0], flat[flat >= 0]
    verts = vor.vertices[flat]
    counts = np.bincount(cell, minlength=n)
    centre = np.stack([np.bincount(cell, weights=verts[:, a], minlength=n) for a in (0, 1)],
                      axis=1) / counts[:, None]
    angle = np.arctan2(verts[:, 1] - centre[cell, 1], verts[:, 0] - centre[cell, 0])
    verts = verts[np.lexsort((angle, cell))]
    outside = ((verts[:, 0] < -tol) | (verts[:, 0] > width + tol) | (verts[:, 1] < -tol)
               | (verts[:, 1] > height + tol))
    clip = unbounded | (np.bincount(cell, weights=outside, minlength=n) > 0)
    cells = np.split(verts, np.cumsum(counts)[:-1])
    for i in np.flatnonzero(clip):
        cells[i] = _clip_to_rectangle(cells[i], width, height)
    return cells


def nodal_integration(
    shape: RKShapeFunctions, width: float, height: float, gauss_order: int = 2
) -> NodalIntegration:
    """Build SCNI smoothed gradients for the particles of ``shape`` on [0, W] x [0, H].

    Args:
        shape: the RK shape functions (their particles, mm).
        width: W, mm.
        height: H, mm.
        gauss_order: Gauss points per cell edge and spoke (1-3).

    Returns:
        The ``NodalIntegration``.

    Raises:
        ValueError: a particle has an empty cell (duplicate particles or a particle outside
            the body), or a cell has a non-positive area.
    """
    polygons = voronoi_cells(shape.particles, width, height)
    n = len(polygons)
    counts = np.array([len(p) for p in polygons])
    if np.any(counts < 3):
        bad = int(np.flatnonzero(counts < 3)[0])
        raise ValueError(f"particle {bad} at {shape.particles[bad].tolist()} has an empty cell "
                         "(duplicate particles or a particle outside the body)")
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    v0 = np.vstack(polygons)
    nxt = np.arange(len(v0)) + 1
    last = start + counts - 1
    nxt[last] = start  # wrap each polygon
    v1 = v0[nxt]
    cell_of_edge = np.repeat(np.arange(n), counts)
    # shoelace areas (CCW -> positive)
    cross = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    areas = 0.5 * np.bincount(cell_of_edge, weights=cross, minlength=n)
    if np.any(areas <= 0):
        raise ValueError("degenerate integration cell (non-positive area)")
    edge = v1 - v0
    # outward normal of a CCW edge, scaled by the edge length: (dy, -dx)
    normal_len = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    t, w = gauss_1d(gauss_order)
    gp = (v0[:, None, :] + t[None, :, None] * edge[:, None, :]).reshape(-1, 2)
    gp_cell = np.repeat(cell_of_edge, len(t))
    gp_weight = np.tile(w, len(v0))
    gp_normal = np.repeat(normal_len, len(t), axis=0)
    # which side of the body each cell edge lies on (both ends on the same side line)
    tol = 1e-9 * max(width, height)
    side = np.full(len(v0), -1)
    for k, (axis, bound) in enumerate(((0, 0.0), (0, width), (1, 0.0), (1, height))):
        on = (np.abs(v0[:, axis] - bound) <= tol) & (np.abs(v1[:, axis] - bound) <= tol)
        side[on] = k
    gp_side = np.repeat(side, len(t))
    values = shape.evaluate(gp).values  # (n_gp, N)
    rows = gp_cell
    cols = np.arange(len(gp))
    scale = gp_weight / areas[gp_cell]
    wx = sp.csr_matrix((scale * gp_normal[:, 0], (rows, cols)), shape=(n, len(gp)))
    wy = sp.csr_matrix((scale * gp_normal[:, 1], (rows, cols)), shape=(n, len(gp)))
    grad_x = (wx @ values).tocsr()
    grad_y = (wy @ values).tocsr()
    # Give both gradients the union pattern (SciPy drops exact zeros from products).
    pattern = (abs(grad_x) + abs(grad_y)).tocsr()
    pattern.sort_indices()
    grad_x = values_on_pattern(grad_x, pattern)
    grad_y = values_on_pattern(grad_y, pattern)

    # Sub-cells: the triangles (node, v_k, v_k+1) of every cell. Their smoothed gradients
    # integrate N n over the cell edge (the Gauss points above) and the two spokes.
    node = shape.particles[cell_of_edge]  # the node of each edge's cell
    spoke = v0 - node  # node -> v_k, one per cell vertex
    spoke_normal = np.stack([spoke[:, 1], -spoke[:, 0]], axis=1)
    sp_pts = (node[:, None, :] + t[None, :, None] * spoke[:, None, :]).reshape(-1, 2)
    sp_values = shape.evaluate(sp_pts).values  # (n_vertices * n_t, N)
    sub_area = 0.5 * (spoke[:, 0] * (v1 - node)[:, 1] - spoke[:, 1] * (v1 - node)[:, 0])
    keep = sub_area > 1e-12 * areas[cell_of_edge]  # a node on its cell's edge: degenerate
    n_edges = len(v0)
    n_t = len(t)
    sub_rows = np.arange(n_edges)
    inv = np.where(keep, 1.0 / np.where(keep, sub_area, 1.0), 0.0)
    grads = []
    for axis in (0, 1):
        # outer edge (Gauss points of edge k) + spoke k (forward) - spoke k+1 (forward)
        outer = sp.csr_matrix(((gp_weight * gp_normal[:, axis] * np.repeat(inv, n_t)),
                               (np.repeat(sub_rows, n_t), np.arange(len(gp)))),
                              shape=(n_edges, len(gp)))
        spoke_w = np.tile(w, n_edges) * np.repeat(spoke_normal[:, axis], n_t)
        fwd = sp.csr_matrix((spoke_w * np.repeat(inv, n_t),
                             (np.repeat(sub_rows, n_t), np.arange(len(sp_pts)))),
                            shape=(n_edges, len(sp_pts)))
        nxt_rows = np.repeat(sub_rows, n_t)
        back = sp.csr_matrix((-(spoke_w[np.repeat(nxt, n_t) * n_t + np.tile(np.arange(n_t),
                                                                           n_edges)])
                              * np.repeat(inv, n_t),
                              (nxt_rows, (np.repeat(nxt, n_t) * n_t
                                          + np.tile(np.arange(n_t), n_edges)))),
                             shape=(n_edges, len(sp_pts)))
        grads.append((outer @ values + (fwd + back) @ sp_values).tocsr())
    return NodalIntegration(areas=areas, grad_x=grad_x, grad_y=grad_y, polygons=polygons,
                            edge_weights_x=wx, edge_weights_y=wy, edge_values=values,
                            gauss_edge=gp_side, gauss_points=gp, gauss_cell=gp_cell,
                            gauss_weight_normal=gp_weight[:, None] * gp_normal,
                            sub_areas=np.where(keep, sub_area, 0.0), sub_cell=cell_of_edge,
                            sub_grad_x=grads[0], sub_grad_y=grads[1])


def values_on_pattern(matrix: sp.csr_matrix, pattern: sp.csr_matrix) -> sp.csr_matrix:
    """``matrix`` re-expressed on ``pattern``'s sparsity structure (zeros where absent).

    ``pattern`` must contain every stored entry of ``matrix``; explicit zeros are kept.

    Args:
        matrix: (n, m) sparse.
        pattern: (n, m) CSR with sorted indices, whose structure is used.

    Returns:
        (n, m) CSR with ``pattern``'s indices and ``matrix``'s values.

    Raises:
        ValueError: ``pattern`` does not contain the matrix's entries.
    """
    matrix = matrix.tocsr()
    matrix.sum_duplicates()
    matrix.sort_indices()
    n_cols = matrix.shape[1]
    key_m = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr)) * n_cols
    key_m += matrix.indices
    key_p = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr)) * n_cols
    key_p += pattern.indices
    data = np.zeros(len(key_p))
    pos = np.searchsorted(key_p, key_m)
    if np.any(pos >= len(key_p)) or np.any(key_p[np.minimum(pos, len(key_p) - 1)] != key_m):
        raise ValueError("pattern does not contain the matrix's entries")
    data[pos] = matrix.data
    return sp.csr_matrix((data, pattern.indices.copy(), pattern.indptr.copy()), shape=matrix.shape)
