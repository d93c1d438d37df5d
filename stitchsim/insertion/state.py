"""The immutable state of an insertion: the track, the tissue's coefficients and
multipliers, the needle pose and the records so far.

Nothing here is changed in place: a step makes a new ``InsertionState`` whose
``previous`` is the state it started from, so undoing a step is keeping the previous
state. One step back is kept, not the chain (``InsertionState.without_previous``): each state
holds its own track (its constraint index arrays grow with the track), so keeping every
earlier state would grow the memory quadratically with the step count.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from stitchsim.insertion.result import StepRecord
from stitchsim.rkpm.discretization import Discretization


def component_basis(rows: sp.csr_matrix) -> sp.csc_matrix:
    """E with column 2 i + a = row i of ``rows`` on displacement component a (dofs 2 J + a).

    Args:
        rows: (m, n_free) sparse shape-function rows.

    Returns:
        (2 n_free, 2 m) CSC E.
    """
    rows = sp.csr_matrix(rows)
    if not rows.has_canonical_format:  # sorted, unique column indices (as COO -> CSC gave)
        rows = rows.copy()
        rows.sum_duplicates()
    n_dof, m = 2 * rows.shape[1], rows.shape[0]
    # CSC straight from the CSR rows: column 2 i + a holds row i's entries at dofs 2 J + a
    per_column = np.repeat(np.diff(rows.indptr), 2)
    indptr = np.concatenate([[0], np.cumsum(per_column)])
    col = np.repeat(np.arange(2 * m), per_column)
    pos = (np.arange(indptr[-1]) - np.repeat(indptr[:-1], per_column)
           + np.repeat(np.repeat(rows.indptr[:-1], 2), per_column))
    indices = 2 * rows.indices[pos] + col % 2
    return sp.csc_matrix((rows.data[pos], indices, indptr), shape=(n_dof, 2 * m))


@dataclass(frozen=True)
class Track:
    """Material points q_0 (entry) ... q_n (tip) of the needle track (reference, mm), their
    shape-function rows on the free unknowns (m, n_free), and where the entries of their
    constraint-curvature terms v_i v_i^T fall in the stiffness's fixed pattern.

    Attributes:
        points: (m, 2) float, q_i (reference), mm.
        rows: (m, n_free) CSR, their shape-function rows on the free unknowns.
        pair_pos: (e,) int, position in the reduced stiffness's data array of each
            curvature entry (``Discretization.locate``).
        pair_i: (e,) int, the track point of each entry.
        pair_p: (e,) int, its dof row (2 J + a).
        pair_q: (e,) int, its dof column.
    """

    points: np.ndarray
    rows: sp.csr_matrix
    pair_pos: np.ndarray
    pair_i: np.ndarray
    pair_p: np.ndarray
    pair_q: np.ndarray

    @classmethod
    def empty(cls, disc: Discretization) -> Track:
        """The track without points on ``disc``."""
        none = np.zeros(0, dtype=np.int64)
        return cls(np.zeros((0, 2)), sp.csr_matrix((0, disc.n_free)), none, none, none, none)

    def __len__(self) -> int:
        return len(self.points)

    def with_point(self, disc: Discretization, point: np.ndarray,
                   average: tuple[np.ndarray, np.ndarray] | None = None) -> Track:
        """The track with ``point`` added as its new tip.

        Args:
            disc: the discretisation.
            point: (2,) float, the new tip's reference point, mm.
            average: None: the point's own shape-function row (the material point);
                (points (p, 2) mm, weights (p,) summing to 1): the weighted mean of their
                rows, so the constraint holds the mean displacement there. Its curvature
                entries outside the stiffness's pattern are left out of ``add_curvature``
                (the assembled tangent, a preconditioner on the Krylov path) and kept in
                ``dof_columns`` (the exact product).

        Returns:
            A new ``Track`` (this one is unchanged).
        """
        if average is None:
            row = disc.reduce_rows(disc.shape.evaluate(point[None, :]).values)
        else:
            points, weights = average
            row = sp.csr_matrix(weights[None, :]) @ disc.reduce_rows(
                disc.shape.evaluate(points).values)
        dofs = (2 * row.indices[:, None] + np.arange(2)).ravel()
        p, q = np.meshgrid(dofs, dofs, indexing="ij")
        p, q = p.ravel(), q.ravel()
        if average is not None:
            inside = disc.in_pattern(p, q)
            p, q = p[inside], q[inside]
        i = len(self.points)
        return Track(np.vstack([self.points, point]), sp.vstack([self.rows, row]).tocsr(),
                     np.concatenate([self.pair_pos, disc.locate(p, q)]),
                     np.concatenate([self.pair_i, np.full(p.size, i)]),
                     np.concatenate([self.pair_p, p]),
                     np.concatenate([self.pair_q, q]))

    @cached_property
    def coo(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``rows`` as (row, col, data) triplets (made once per track)."""
        c = self.rows.tocoo()
        return c.row, c.col, c.data

    @cached_property
    def component_basis(self) -> sp.csc_matrix:
        """E (2 n_free, 2 m): column 2 i + a is point i's shape-function row on displacement
        component a (the constant columns of the constraint gradients, ``problem``)."""
        return component_basis(self.rows)

    @cached_property
    def _dof_pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row of each entry, dof indices 2 J + a interleaved, indptr) of E^T's rows
        grouped per point: the pattern of ``dof_columns``, made once per track."""
        row, col, _ = self.coo
        dofs = np.stack([2 * col, 2 * col + 1], axis=1).ravel()
        return row, dofs, 2 * self.rows.indptr

    def dof_columns(self, direction: np.ndarray) -> sp.csc_matrix:
        """Column i = Ntilde_i^T direction_i: point i's shape-function row times its
        direction (the normal: U, the tangent: V), on E's pattern.

        Args:
            direction: (m, 2) float unit vectors, one per track point.

        Returns:
            (2 n_free, m) CSC.
        """
        row, dofs, indptr = self._dof_pattern
        data = (self.coo[2][:, None] * direction[row]).ravel()
        return sp.csc_matrix((data, dofs, indptr), shape=(2 * self.rows.shape[1], len(self)))

    def add_curvature(self, K: sp.csr_matrix, V: np.ndarray, weights: np.ndarray) -> None:
        """K += sum_i weights_i v_i v_i^T in place on K's fixed pattern (v_i = V[:, i]).

        (K is the Newton iteration's freshly assembled stiffness, not part of any state.)

        Args:
            K: (2 n_free, 2 n_free) CSR on the discretisation's pattern, N/mm per mm
                thickness; changed in place.
            V: (2 n_free, m) float, the columns v_i.
            weights: (m,) float, e.g. lam_i / rho_i, N/mm per mm thickness.
        """
        values = weights[self.pair_i] * V[self.pair_p, self.pair_i] * V[self.pair_q,
                                                                        self.pair_i]
        K.data += np.bincount(self.pair_pos, weights=values, minlength=K.nnz)


@dataclass(frozen=True)
class TipLoad:
    """The cutting force spread around a tip point: f = magnitude * w (x) t(x_tip).

    Each field's shape and unit is in the comment next to it."""

    spread: np.ndarray  # w on the free unknowns (n_free,)
    spread_full: np.ndarray  # w in the full space (N,), sums to 1
    point: int  # index of the tip in the track
    magnitude: float  # N per mm thickness

    @cached_property
    def component_basis(self) -> sp.csc_matrix:
        """E (2 n_free, 2): w on displacement component x, on y."""
        return component_basis(sp.csr_matrix(self.spread[None, :]))

    def scaled(self, factor: float) -> TipLoad:
        """The same load with its magnitude times ``factor`` (dimensionless)."""
        return TipLoad(self.spread, self.spread_full, self.point, self.magnitude * factor)


@dataclass(frozen=True)
class InsertionState:
    """One equilibrium of the insertion (step 0: the undeformed tissue, needle at the entry).

    The fields with a comment next to them are documented there; the others:

    Attributes:
        track: the track points (``Track``).
        tip_loads: the cutting loads of this equilibrium (``TipLoad``).
        turn_rad: the rotation count, rad (sets the track growth, eq. 10).
        theta_rad: the needle pose angle recorded at this step, rad (continuous, never
            turning back; at step 0 the entry angle).
        records: one ``StepRecord`` per step so far.
    """

    track: Track
    d_free: np.ndarray  # (n_free, 2) mm
    #: (m,) normal contact forces of the track points, N per mm thickness, then the
    #: grasp's holding multipliers (2 per held point), if any
    multipliers: np.ndarray
    centre: np.ndarray  # needle centre O (2,) mm
    forces: np.ndarray  # friction F_i per mm thickness (m,)
    tip_loads: tuple[TipLoad, ...]
    turn_rad: float
    theta_rad: float
    records: tuple[StepRecord, ...] = ()
    #: d_free after each step, step 0 first (the displacement field of the result)
    history: tuple[np.ndarray, ...] = ()
    #: the state this step started from, without its own ``previous`` (one step back)
    previous: InsertionState | None = None
    #: the grasper's jaws' offset from their reference position (mm); zero without a grasp
    grasp_offset_mm: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))

    @property
    def n_steps(self) -> int:
        """Steps recorded so far (0 at step 0)."""
        return len(self.records)

    def without_previous(self) -> InsertionState:
        """This state without its link to the one before (its arrays are shared)."""
        return dataclasses.replace(self, previous=None)
