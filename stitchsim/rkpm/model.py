"""Public tissue-model API: a rectangle of SVK tissue, its supports and loads, and the solve.

Units: mm, N, MPa (N/mm^2). The model is 2D plane strain per unit thickness:
tractions are nominal (N per mm of reference edge per mm of thickness = MPa),
point forces are N per mm of thickness, body forces N/mm^3.

    m = RKPMModel(width_mm=100, height_mm=50, spacing_mm=2.5, lam=0.189151, mu=0.147688)
    m.clamp_edge("right")
    m.add_edge_traction("top", x_range=(20, 40), traction=(0.02, 0.0))
    sol = m.solve(load_steps=10)
    u = sol.displacement(points)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stitchsim.rkpm.discretization import EDGES, Discretization
from stitchsim.rkpm.integration import gauss_1d
from stitchsim.rkpm.linalg import SparseSolver
from stitchsim.rkpm.material import DEFAULT_MATERIAL, MATERIALS
from stitchsim.rkpm.particles import (  # noqa: F401  (re-exported: the model's layouts)
    DEFAULT_DILATION_FACTOR,
    graded_particle_count,
    graded_particles,
    grid_particles,
    jittered_particles,
)
from stitchsim.rkpm.solver import (
    Linearization,
    NewtonSettings,
    continuation,
)

#: alpha of the sub-cell stabilisation of nodal integration (see ``discretization``).
DEFAULT_STABILIZATION = 0.5


def _finite_positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return value


def _finite_vector(name: str, value: ArrayLike, length: int = 2) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {length} numbers, got {value!r}") from None
    if arr.shape != (length,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {length} finite numbers, got {value!r}")
    return arr


@dataclass(frozen=True)
class _Traction:
    edge: str
    interval: tuple[float, float]
    traction: np.ndarray | Callable[[np.ndarray], np.ndarray]

    def at(self, points: np.ndarray) -> np.ndarray:
        if callable(self.traction):
            values = np.asarray(self.traction(points), dtype=float)
            if values.shape != points.shape or not np.all(np.isfinite(values)):
                raise ValueError(f"traction function on edge {self.edge!r} must return finite "
                                 f"(n, 2) values for (n, 2) points")
            return values
        return np.broadcast_to(self.traction, points.shape)


class RKPMSolution:
    """A converged state: coefficients d of u(X) = sum_I N_I(X) d_I.

    Args:
        discretization: the model's discretisation.
        coefficients: (N, 2) float, all coefficients d (x, y per particle), mm.
        residual_full: (N, 2) float, f_int - f_ext in the full space, N per mm thickness
            (for ``support_reactions``).
        newton_iterations: Newton iterations of the solve, over all increments.
        residual_histories: ||R|| per iterate, one list per load increment.
        load_increments: converged load increments.
    """

    def __init__(self, discretization: Discretization, coefficients: np.ndarray,
                 residual_full: np.ndarray, newton_iterations: int,
                 residual_histories: list[list[float]], load_increments: int):
        self.discretization = discretization
        self.coefficients = coefficients
        self.newton_iterations = newton_iterations
        self.residual_histories = residual_histories
        self.load_increments = load_increments
        self._residual_full = residual_full

    def displacement(self, points: ArrayLike) -> np.ndarray:
        """The displacement at reference points (vectorised).

        Args:
            points: (n, 2) or (2,) float, reference points, mm.

        Returns:
            (n, 2) float u, mm.
        """
        u, _ = self.discretization.evaluate(np.atleast_2d(points), self.coefficients)
        return u

    def deformation_gradient(self, points: ArrayLike) -> np.ndarray:
        """F = I + grad_X u at reference points.

        Args:
            points: (n, 2) or (2,) float, reference points, mm.

        Returns:
            (n, 2, 2) float F, dimensionless.
        """
        _, F = self.discretization.evaluate(np.atleast_2d(points), self.coefficients, True)
        return F

    @property
    def particle_displacements(self) -> np.ndarray:
        """u at the particles (N, 2) mm (not the coefficients: RK does not interpolate)."""
        return self.displacement(self.discretization.particles)

    @property
    def strain_energy(self) -> float:
        """Total strain energy per mm thickness (N mm / mm)."""
        return self.discretization.strain_energy(self.coefficients)

    def support_reactions(self) -> tuple[np.ndarray, np.ndarray]:
        """The forces the fixed edges apply to the body (``Discretization.support_reactions``).

        Returns:
            (points, forces): (k, 2) float reference points, mm, and (k, 2) float forces
            there, N per mm thickness.
        """
        return self.discretization.support_reactions(self.coefficients, self._residual_full)


class RKPMModel:
    """Hyperelastic (SVK or neo-Hookean, plane strain) RKPM tissue on [0, W] x [0, H] mm.

    Args:
        width_mm: body width W, mm.
        height_mm: body height H, mm.
        spacing_mm: particle spacing h, mm; the grid uses the nearest spacing that divides
            W, H.
        lam: Lamé parameter lambda, MPa.
        mu: Lamé parameter mu (shear modulus), MPa.
        dilation_factor: c of the kernel half-width a = c * h (tensor-product cubic
            B-spline), dimensionless; > 1.
        particles: optional (N, 2) float custom layout, mm (e.g. ``jittered_particles``),
            instead of the grid.
        particle_spacing: optional (N,) float local spacing of a custom layout, mm
            (default ``spacing_mm`` everywhere); each particle's kernel half-width is
            ``dilation_factor`` times it.
        stabilization: alpha of the sub-cell stabilisation (``Discretization``),
            dimensionless, >= 0.
        material: "neo-hookean" (default) or "svk" (Saint Venant-Kirchhoff)
            (``stitchsim.rkpm.material``).

    Raises:
        ValueError: a size, modulus or factor that is not finite and positive, a spacing
            larger than the body, an unknown material, particles outside the body, or a
            ``particle_spacing`` that is not one positive value per particle.
    """

    def __init__(self, width_mm: float, height_mm: float, spacing_mm: float, lam: float,
                 mu: float, *, dilation_factor: float = DEFAULT_DILATION_FACTOR,
                 particles: ArrayLike | None = None,
                 particle_spacing: ArrayLike | None = None,
                 stabilization: float = DEFAULT_STABILIZATION,
                 material: str = DEFAULT_MATERIAL):
        self.width = _finite_positive("width_mm", width_mm)
        self.height = _finite_positive("height_mm", height_mm)
        self.spacing = _finite_positive("spacing_mm", spacing_mm)
        if self.spacing > min(self.width, self.height):
            raise ValueError(f"spacing_mm={spacing_mm} is larger than the body "
                             f"({self.width} x {self.height} mm)")
        if material not in MATERIALS:
            raise ValueError(f"material must be one of {sorted(MATERIALS)}, got {material!r}")
        self.material = MATERIALS[material](_finite_positive("lam", lam),
                                            _finite_positive("mu", mu))
        self.dilation_factor = _finite_positive("dilation_factor", dilation_factor)
        try:
            self.stabilization = float(stabilization)
        except (TypeError, ValueError):
            raise ValueError(f"stabilization must be a number, got {stabilization!r}") from None
        if not (np.isfinite(self.stabilization) and self.stabilization >= 0):
            raise ValueError(f"stabilization must be >= 0, got {stabilization!r}")
        if self.dilation_factor <= 1.0:
            raise ValueError("dilation_factor must exceed 1 (the linear basis needs overlap)")
        if particles is None:
            self.particles = grid_particles(self.width, self.height, self.spacing)
        else:
            pts = np.asarray(particles, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
                raise ValueError("particles must be a finite (N, 2) array")
            tol = 1e-9 * max(self.width, self.height)
            if (pts.min(axis=0) < -tol).any() or (pts[:, 0] > self.width + tol).any() or (
                    pts[:, 1] > self.height + tol).any():
                raise ValueError("particles must lie inside [0, width_mm] x [0, height_mm]")
            self.particles = pts
        if particle_spacing is None:
            self.particle_spacing = np.full(len(self.particles), self.spacing)
        else:
            local = np.asarray(particle_spacing, dtype=float)
            if local.shape != (len(self.particles),) or not np.all(np.isfinite(local)) or (
                    local <= 0).any():
                raise ValueError("particle_spacing must be positive, one value per particle")
            self.particle_spacing = local
        self._fixed: dict[str, Callable[[np.ndarray], np.ndarray]] = {}
        self._tractions: list[_Traction] = []
        self._point_forces: list[tuple[np.ndarray, np.ndarray]] = []
        self._body_force = np.zeros(2)
        self._foundations: dict[str, float] = {}
        self._discretization: Discretization | None = None

    # ------------------------------------------------------------- boundary
    @staticmethod
    def _check_edge(edge: str) -> str:
        if edge not in EDGES:
            raise ValueError(f"edge must be one of {', '.join(EDGES)}; got {edge!r}")
        return edge

    def clamp_edge(self, edge: str) -> None:
        """u = 0 on the whole edge (transformation method, exact at the edge's particles).

        Args:
            edge: one of "left", "right", "bottom", "top".

        Raises:
            ValueError: an unknown edge.
        """
        self.prescribe_edge_displacement(edge, lambda p: np.zeros_like(p))

    def prescribe_edge_displacement(self, edge: str,
                                    displacement: Callable[[np.ndarray], np.ndarray]) -> None:
        """u = displacement(X) on the edge (at full load; scaled by the load factor).

        Args:
            edge: one of "left", "right", "bottom", "top".
            displacement: maps (n, 2) reference points, mm, to (n, 2) displacements, mm.

        Raises:
            ValueError: an unknown edge, or ``displacement`` is not callable.
        """
        self._check_edge(edge)
        if not callable(displacement):
            raise ValueError("displacement must be a callable mapping (n, 2) points to (n, 2)")
        self._fixed[edge] = displacement
        self._discretization = None

    def support_edge(self, edge: str, stiffness: float) -> None:
        """A frictionless elastic support under the edge (e.g. the table under the block):
        springs on the displacement component normal to the edge; tangential motion is free.

        Args:
            edge: one of "left", "right", "bottom", "top".
            stiffness: spring stiffness, MPa/mm (N per mm^2 of edge per mm of normal
                displacement).

        Raises:
            ValueError: an unknown edge, or a stiffness that is not finite and positive.
        """
        self._check_edge(edge)
        self._foundations[edge] = _finite_positive("stiffness", stiffness)
        self._discretization = None

    def _edge_interval(self, edge: str, x_range, y_range) -> tuple[float, float]:
        along_x = edge in ("top", "bottom")
        rng, name, other = (x_range, "x_range", y_range) if along_x else (y_range, "y_range",
                                                                          x_range)
        length = self.width if along_x else self.height
        if other is not None:
            raise ValueError(f"edge {edge!r} runs along {'x' if along_x else 'y'}; "
                             f"give {name}, not {'y_range' if along_x else 'x_range'}")
        if rng is None:
            return 0.0, length
        lo, hi = _finite_vector(name, rng)
        if not (0.0 <= lo < hi <= length):
            raise ValueError(f"{name}={tuple(rng)} must satisfy 0 <= start < end <= {length} "
                             f"(the {edge} edge)")
        return float(lo), float(hi)

    def add_edge_traction(
        self,
        edge: str,
        x_range: Sequence[float] | None = None,
        y_range: Sequence[float] | None = None,
        traction: Sequence[float] | Callable[[np.ndarray], np.ndarray] = (0.0, 0.0),
    ) -> None:
        """Dead-load nominal traction on part of an edge (the whole edge by default).

        It is integrated with 3-point Gauss rules on pieces of at most h/4, so a uniform
        traction's resultant is exact.

        Args:
            edge: one of "left", "right", "bottom", "top".
            x_range: (start, end) along x, mm, for the top or bottom edge; None: all of it.
            y_range: (start, end) along y, mm, for the left or right edge; None: all of it.
            traction: a constant (2,) traction, MPa, or a function of the reference points
                (n, 2) mm on the edge returning (n, 2) MPa.

        Raises:
            ValueError: an unknown edge, the range of the other axis, a range outside the
                edge, or a traction that is not 2 finite numbers.
        """
        self._check_edge(edge)
        interval = self._edge_interval(edge, x_range, y_range)
        value = traction if callable(traction) else _finite_vector("traction", traction)
        self._tractions.append(_Traction(edge, interval, value))

    def add_point_force(self, point: Sequence[float], force: Sequence[float]) -> None:
        """Dead-load force at a material point, spread by N_I(point).

        Args:
            point: (2,) reference point, mm.
            force: (2,) force, N per mm thickness.

        Raises:
            ValueError: the point lies outside the body, or a value is not 2 finite numbers.
        """
        p = _finite_vector("point", point)
        if not (0 <= p[0] <= self.width and 0 <= p[1] <= self.height):
            raise ValueError(f"point {tuple(p)} lies outside the body")
        self._point_forces.append((p, _finite_vector("force", force)))

    def set_body_force(self, body_force: Sequence[float]) -> None:
        """Dead-load body force per reference volume.

        Args:
            body_force: (2,) float, N/mm^3.

        Raises:
            ValueError: not 2 finite numbers.
        """
        self._body_force = _finite_vector("body_force", body_force)

    # ---------------------------------------------------------------- build
    @property
    def discretization(self) -> Discretization:
        """The discretisation, built on first use after a change of the supports."""
        if self._discretization is None:
            self._discretization = Discretization(
                self.particles, self.width, self.height,
                self.dilation_factor * self.particle_spacing,
                self.material, self._fixed, stabilization=self.stabilization,
                foundations=self._foundations)
        return self._discretization

    def external_force(self) -> np.ndarray:
        """Nodal dead loads at full load, full space: (N, 2) float, N per mm thickness."""
        disc = self.discretization
        f = np.zeros((len(self.particles), 2))
        t, w = gauss_1d(3)
        for tr in self._tractions:
            lo, hi = tr.interval
            n_pieces = max(1, int(np.ceil((hi - lo) / (self.particle_spacing.min() / 4))))
            edges = np.linspace(lo, hi, n_pieces + 1)
            s = (edges[:-1, None] + t[None, :] * np.diff(edges)[:, None]).ravel()
            ws = (np.diff(edges)[:, None] * w[None, :]).ravel()
            fixed_coord = {"left": 0.0, "right": self.width, "bottom": 0.0,
                           "top": self.height}[tr.edge]
            if tr.edge in ("top", "bottom"):
                pts = np.column_stack([s, np.full_like(s, fixed_coord)])
            else:
                pts = np.column_stack([np.full_like(s, fixed_coord), s])
            values = disc.shape.evaluate(pts).values  # (n_gp, N)
            f += values.T @ (ws[:, None] * tr.at(pts))
        if self._point_forces:
            pts = np.array([p for p, _ in self._point_forces])
            forces = np.array([fv for _, fv in self._point_forces])
            f += disc.shape.evaluate(pts).values.T @ forces
        if np.any(self._body_force != 0):
            nodal = disc.shape.evaluate(disc.particles).values  # N_I(X_c)
            f += (nodal.T @ disc.integration.areas)[:, None] * self._body_force[None, :]
        return f

    # ---------------------------------------------------------------- solve
    def solve(self, load_steps: int = 10, settings: NewtonSettings | None = None,
              solver_backend: str | None = None) -> RKPMSolution:
        """Static equilibrium by Newton-Raphson with ``load_steps`` load increments.

        Dead loads and prescribed displacements are scaled together by the load
        factor. A failed increment is halved (``solver.continuation``).

        Args:
            load_steps: equal load increments to start with (>= 1).
            settings: Newton's options; None: ``NewtonSettings()``.
            solver_backend: "pardiso" or "superlu"; None: ``settings.backend``.

        Returns:
            The converged ``RKPMSolution`` at full load.

        Raises:
            ValueError: ``load_steps`` is not a positive integer.
            ConvergenceError: an increment failed even after halving.
        """
        if not isinstance(load_steps, int | np.integer) or load_steps < 1:
            raise ValueError(f"load_steps must be a positive integer, got {load_steps!r}")
        disc = self.discretization
        f_ext_full = self.external_force()
        f_ext = disc.reduce(f_ext_full).ravel()
        settings = settings or NewtonSettings()
        solver = SparseSolver(solver_backend or settings.backend, symmetric=disc.symmetric)

        def problem_at(s: float):
            def linearize(x, lam, tangent=True, screen=False):  # (never screens)
                d_full = disc.expand(x.reshape(-1, 2), s)
                asm = disc.assemble(d_full, tangent)
                scale = max(s * np.linalg.norm(f_ext), np.linalg.norm(asm.internal_force_full),
                            1e-300)
                return Linearization(asm.internal_force.ravel() - s * f_ext, asm.stiffness,
                                     force_scale=scale, invalid=inversion_message(asm))
            return linearize

        result = continuation(problem_at, np.zeros(2 * disc.n_free), load_steps=load_steps,
                              settings=settings, solver=solver,
                              where="tissue solve", length_scale=self.spacing)
        d_full = disc.expand(result.x.reshape(-1, 2), 1.0)
        residual_full = disc.internal_force_full(d_full) - f_ext_full
        return RKPMSolution(disc, d_full, residual_full, result.newton_iterations,
                            result.residual_histories, result.increments)


def inversion_message(asm) -> str:
    """Non-empty when the state inverts the material somewhere (det F <= 0): not admissible.

    Args:
        asm: an ``Assembly`` (its ``min_jacobian`` and ``min_jacobian_at``).

    Returns:
        "" for an admissible state, else a one-line message naming det F and X (mm).
    """
    return jacobian_message(asm.min_jacobian, asm.min_jacobian_at)


def jacobian_message(min_jacobian: float, at: np.ndarray) -> str:
    """``inversion_message`` from the smallest det F and where it is.

    Args:
        min_jacobian: the smallest det F, dimensionless.
        at: (2,) float, the reference point X where it is, mm.

    Returns:
        "" when ``min_jacobian`` > 0, else the message.
    """
    if min_jacobian > 0.0:
        return ""
    x, y = at
    return f"material inverted (det F = {min_jacobian:.3g}) near X = ({x:.3g}, {y:.3g}) mm"


def solution_from_coefficients(discretization: Discretization,
                               coefficients: NDArray[np.float64]) -> RKPMSolution:
    """Wrap given full coefficients (e.g. an imposed field, for tests) as a solution.

    Args:
        discretization: the discretisation they belong to.
        coefficients: (N, 2) float, all coefficients d, mm.

    Returns:
        An ``RKPMSolution`` with no Newton history; its residual is f_int (no loads).
    """
    residual = discretization.internal_force_full(coefficients)
    return RKPMSolution(discretization, coefficients, residual, 0, [], 0)
