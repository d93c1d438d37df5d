"""Curved-needle geometry and the needle-track forces and constraints (paper eqs. 4-6, 9).

The needle is a rigid circular arc of radius R about its centre O (tissue
plane, mm). Its pose is (O, theta): theta is the polar angle of the TIP about
O, rad CCW from +x; it turns by ``turn_sign * step_rad`` each insertion step
(turn_sign = -1 clockwise, +1 counter-clockwise).

Track. The material points q_i (reference coordinates) the tip has passed.
With x_i = q_i + u(q_i) their deformed positions, rho_i = |x_i - O|, the
outward normal n_i = (x_i - O) / rho_i and the CCW tangent tau_i = J n_i
(J = rotation by +90 deg):

    g_i   = rho_i - R = 0                  no motion across the needle (eq. 5)
    f_i   = F_i t_i,  t_i = turn_sign tau_i along the needle's motion (eq. 4)

F_i is the friction of the needle length around q_i (trapezoidal rule on
the track, friction per mm of inserted length) plus, at the tip, the cutting
force. The multipliers lam_i of the constraints are the normal contact
forces (force on the tissue -lam_i n_i). Forces act at material points that
are not particles, so they are spread with the shape functions at q_i, never
snapped to a particle. All forces here are per mm of thickness (the paper's
per-object forces divided by ``thickness_mm``).

Linearisation (the constraint gradient a_i = Ntilde_i^T n_i and b_i = Ntilde_i^T tau_i,
Ntilde_i = the shape-function row of q_i on the free unknowns; not to be confused with the
displacement u(q_i)):

    dg_i/dd            = a_i^T
    d(lam_i n_i)/dd    = lam_i / rho_i * b_i b_i^T       (constraint curvature)
    -d(F_i t_i)/dd     = turn_sign F_i / rho_i * a_i b_i^T (follower friction)

The last term points along a_i, the constraint gradient: ``solver`` absorbs
it exactly into the multiplier update. ``TrackState`` holds the a_i as the columns of
``U`` and the b_i as those of ``V``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # rotation by +90 degrees


def polar(angle: NDArray[np.float64] | float) -> np.ndarray:
    """Unit vectors (cos a, sin a).

    Args:
        angle: polar angles a, rad, a scalar or any shape.

    Returns:
        (..., 2) float, the shape of ``angle`` plus a last axis of 2.
    """
    angle = np.asarray(angle, dtype=float)
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def arc_point(centre: NDArray[np.float64], radius: float, angle: float) -> np.ndarray:
    """Point of the needle circle at polar angle ``angle``.

    Args:
        centre: (2,) float, the needle centre O, mm.
        radius: R, mm.
        angle: polar angle about O, rad, CCW from +x.

    Returns:
        (2,) float, mm.
    """
    return np.asarray(centre, dtype=float) + radius * polar(angle)


def initial_tip_guess(previous_tip: NDArray[np.float64], theta_previous: float,
                      theta_new: float, radius: float) -> np.ndarray:
    """Starting point for the new tip (our reading of the paper's eq. 11): the previous tip
    moved by IS = R |d theta| along the chord direction of the nominal circle.

    Args:
        previous_tip: (2,) float, the previous tip (reference), mm.
        theta_previous: the previous angle, rad (the tip search passes the rotation
            count).
        theta_new: the new angle, rad (not equal to ``theta_previous``).
        radius: R, mm.

    Returns:
        (2,) float, the guess (reference), mm.
    """
    chord = polar(theta_new) - polar(theta_previous)
    step = radius * abs(theta_new - theta_previous)
    return np.asarray(previous_tip, dtype=float) + step * chord / np.linalg.norm(chord)


def friction_magnitudes(track: NDArray[np.float64], friction_per_mm: float) -> np.ndarray:
    """F_i along the track q_0 (entry) ... q_n (tip): the trapezoidal rule for friction per
    mm of inserted length over the track's segments.

    Args:
        track: (m, 2) float, the track's reference points, mm.
        friction_per_mm: friction per mm of inserted length, N/mm (the insertion passes it
            per mm of thickness: N/mm per mm thickness).

    Returns:
        (m,) float F_i, N (per mm of thickness where ``friction_per_mm`` is); zeros for
        fewer than 2 points.
    """
    forces = np.zeros(len(track))
    if len(track) >= 2:
        half = 0.5 * friction_per_mm * np.linalg.norm(np.diff(track, axis=0), axis=1)
        forces[:-1] += half
        forces[1:] += half
    return forces


#: A bump's quadrature points lie at most this fraction of the particle spacing apart
#: (``bump_points_per_radius``); coarser, they act as point loads on the particles between.
BUMP_QUADRATURE_SPACING = 0.6


def bump_points_per_radius(radius_mm: float, spacing_mm: float) -> int:
    """Grid points per radius for ``tip_load_points``: at least 4, and at most
    ``BUMP_QUADRATURE_SPACING`` * ``spacing_mm`` apart.

    Args:
        radius_mm: the bump's radius, mm.
        spacing_mm: the smallest particle spacing of the model, mm (> 0).

    Returns:
        The count (4 at the default needle zone, 0.625 mm, with a 1.5 mm bump).
    """
    return max(4, math.ceil(radius_mm / (BUMP_QUADRATURE_SPACING * spacing_mm) - 1e-9))


@dataclass(frozen=True)
class BumpMeans:
    """Each of n points' mean over its own bump (``tip_load_points``): the bumps' quadrature
    points stacked, their weights, and where each point's run starts.

    Attributes:
        points: (q, 2) float, every bump's quadrature points, reference, mm.
        weights: (q,) float, their weights (each point's summing to 1).
        starts: (n,) int, the index in ``points`` where each point's bump starts.
    """

    points: np.ndarray
    weights: np.ndarray
    starts: np.ndarray

    @classmethod
    def of(cls, points: NDArray[np.float64], radius_mm: float, width: float, height: float,
           per_radius: int) -> BumpMeans:
        """The bumps of radius ``radius_mm`` around ``points`` ((n, 2) mm), cut to the body
        [0, width] x [0, height] mm (``tip_load_points``)."""
        bumps = [tip_load_points(p, radius_mm, width, height, per_radius)
                 for p in np.atleast_2d(np.asarray(points, dtype=float))]
        counts = [len(w) for _, w in bumps]
        return cls(np.vstack([q for q, _ in bumps]), np.concatenate([w for _, w in bumps]),
                   np.cumsum([0] + counts[:-1]))

    def mean(self, values: np.ndarray, axis: int = 0) -> np.ndarray:
        """Each point's weighted mean of ``values`` given at ``points`` along ``axis``."""
        shape = [1] * values.ndim
        shape[axis] = -1
        return np.add.reduceat(values * self.weights.reshape(shape), self.starts, axis=axis)

    def matrix(self) -> sp.csr_matrix:
        """The (n, q) sparse matrix of the means: row i averages over point i's bump."""
        rows = np.repeat(np.arange(len(self.starts)),
                         np.diff(np.append(self.starts, len(self.weights))))
        return sp.csr_matrix((self.weights, (rows, np.arange(len(self.weights)))),
                             shape=(len(self.starts), len(self.weights)))


def tip_load_points(tip: NDArray[np.float64], radius_mm: float, width: float, height: float,
                    per_radius: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature points and weights (summing to 1) that spread the cutting force over the
    material around the tip: a cubic B-spline bump of radius ``radius_mm`` in the reference
    configuration, cut to the body (a tensor grid of spacing radius / per_radius, the
    trapezoid rule's half weight on the body's edges). Radius 0 gives the point load at the
    tip itself.

    A point force in 2D has a singular (log) displacement field: resolved finely enough it
    inverts the soft tissue next to the tip. A bump of fixed physical size converges under
    refinement instead.

    Args:
        tip: (2,) float, the tip's reference point, mm.
        radius_mm: the bump's radius, mm (<= 0: the point load at the tip).
        width: W of the body, mm.
        height: H of the body, mm.
        per_radius: grid points per radius along each axis.

    Returns:
        (points, weights): (p, 2) float reference points, mm, and (p,) float weights,
        dimensionless, summing to 1.
    """
    if radius_mm <= 0:
        return np.asarray(tip, dtype=float)[None, :], np.ones(1)
    from stitchsim.rkpm.kernel import cubic_bspline

    offsets = np.linspace(-radius_mm, radius_mm, 2 * per_radius + 1)
    gx, gy = np.meshgrid(offsets, offsets)
    pts = np.asarray(tip, dtype=float) + np.column_stack([gx.ravel(), gy.ravel()])
    w, _ = cubic_bspline(np.hypot(gx.ravel(), gy.ravel()) / radius_mm)
    inside = (pts[:, 0] >= 0) & (pts[:, 0] <= width) & (pts[:, 1] >= 0) & (pts[:, 1] <= height)
    # the trapezoid rule where the body cuts the grid: half weight on an edge (a bump
    # centred on the top surface, the entry's, is otherwise first order in the grid)
    on_x = (pts[:, 0] == 0) | (pts[:, 0] == width)
    on_y = (pts[:, 1] == 0) | (pts[:, 1] == height)
    w = w * np.where(on_x, 0.5, 1.0) * np.where(on_y, 0.5, 1.0)
    keep = inside & (w > 0)
    return pts[keep], w[keep] / w[keep].sum()


@dataclass
class TrackState:
    """The needle track at one state of the tissue (all arrays over the m track points).

    Each field's shape and unit is in the comment next to it (``normal``, ``tangent``, ``U``
    and ``V`` are dimensionless; the dofs of ``U`` and ``V`` are 2 J + a, interleaved x, y
    per free particle)."""

    deformed: np.ndarray  # x_i (m, 2) mm
    rho: np.ndarray  # |x_i - O| (m,) mm
    normal: np.ndarray  # n_i (m, 2)
    tangent: np.ndarray  # tau_i, CCW (m, 2)
    U: np.ndarray  # (n_dof, m) constraint gradients a_i = Ntilde_i^T n_i (columns)
    V: np.ndarray  # (n_dof, m) b_i = Ntilde_i^T tau_i (columns)


def track_state(rows: sp.csr_matrix, reference: np.ndarray, d_free: np.ndarray,
                centre: np.ndarray, coo: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                ) -> TrackState:
    """Evaluate the track at free coefficients d_free.

    Args:
        rows: (m, n_free) CSR shape-function rows of the track points on the free unknowns.
        reference: (m, 2) float, the track points q_i (reference), mm.
        d_free: (n_free, 2) float, free coefficients, mm.
        centre: (2,) float, the needle centre O, mm.
        coo: rows' (row, col, data) triplets, if already at hand (``Track.coo``).

    Returns:
        The ``TrackState``.
    """
    u = rows @ d_free
    x = reference + u
    rel = x - centre
    rho = np.linalg.norm(rel, axis=1)
    normal = rel / rho[:, None]
    tangent = normal @ _J.T
    if coo is None:
        c = rows.tocoo()
        coo = (c.row, c.col, c.data)
    row, col, data = coo
    n_dof = 2 * rows.shape[1]
    m = rows.shape[0]
    # U[2 J + a, i] = sum N_iJ n_ia (a bincount: summed like np.add.at, 20x faster)
    flat = np.concatenate([(2 * col) * m + row, (2 * col + 1) * m + row])
    U = np.bincount(flat, weights=np.concatenate([data * normal[row, 0], data * normal[row, 1]]),
                    minlength=n_dof * m).reshape(n_dof, m)
    V = np.bincount(flat, weights=np.concatenate([data * tangent[row, 0],
                                                  data * tangent[row, 1]]),
                    minlength=n_dof * m).reshape(n_dof, m)
    return TrackState(x, rho, normal, tangent, U, V)
