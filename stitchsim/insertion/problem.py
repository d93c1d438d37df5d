"""The equilibrium of the tissue with the needle in it (paper eqs. 4-9), as pure functions.

Given the tissue (``NeedleTissue``: the RKPM model, the needle's constants, the solver)
and a set of constraints on material points, ``equilibrium_problem`` returns the Newton
problem (x, lam) -> ``Linearization``; ``solve_equilibrium`` solves it for a needle
centre and loads from a previous state, with load stepping as the fallback. Nothing
here changes a state.

Constraints are a composable tuple: ``NeedleTrack`` (track points held on the needle's
arc, friction along it, the cutting force at the tip) and ``PointHold`` (material points
held at given deformed positions, e.g. by a grasper's jaws). Their multipliers are
stacked in order; each set linearises itself and adds its terms.

Units: the 2D model carries forces per mm of thickness (N/mm), lengths in mm; the
residual is in N per mm of thickness, the stiffness in N/mm per mm of thickness.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from stitchsim.errors import InputError
from stitchsim.insertion.state import InsertionState, TipLoad, Track
from stitchsim.needle import (
    BumpMeans,
    TrackState,
    bump_points_per_radius,
    tip_load_points,
    track_state,
)
from stitchsim.rkpm.discretization import Discretization
from stitchsim.rkpm.linalg import SparseSolver
from stitchsim.rkpm.model import (
    RKPMModel,
    graded_particles,
    inversion_message,
    jacobian_message,
)
from stitchsim.rkpm.solver import Linearization, NewtonSettings, Problem, continuation, newton
from stitchsim.scenario import Scenario, needle_zones


def build_tissue(scenario: Scenario) -> RKPMModel:
    """The RKPM tissue of a scenario: graded particles (``spacing_mm`` far from the needle,
    ``needle_spacing_mm`` around the bite), the clamp, and the optional table support.

    Args:
        scenario: the scenario (its ``[tissue]`` and the needle zones around the bite).

    Returns:
        The ``RKPMModel``, its discretisation not yet built.
    """
    t = scenario.tissue
    particles, local = graded_particles(t.width_mm, t.height_mm, t.spacing_mm,
                                        needle_zones(scenario))
    model = RKPMModel(t.width_mm, t.height_mm, t.spacing_mm, t.lam_MPa, t.mu_MPa,
                      dilation_factor=t.dilation_factor, particles=particles,
                      particle_spacing=local, material=t.material)
    model.clamp_edge(t.clamped_edge)
    if t.supported_edge != "none":
        model.support_edge(t.supported_edge, t.support_stiffness_MPa_per_mm)
    return model


#: Tissue models kept per process (``tissue_model``): the most recent this many.
MODEL_CACHE_SIZE = 2
_MODELS: OrderedDict[tuple, RKPMModel] = OrderedDict()


def tissue_model(scenario: Scenario) -> RKPMModel:
    """``build_tissue(scenario)`` with its discretisation built, shared by the insertions
    of one process on the same tissue (same ``[tissue]`` table and needle zones: Table 1's
    three runs of an object, an optimiser's or a planner's insertions), the
    ``MODEL_CACHE_SIZE`` most recent kept. The model is never changed after it is built
    (the discretisation's lazily built product operators are the same for every caller),
    so sharing it changes no result; ``clear_tissue_models`` empties the cache (a benchmark
    of the set-up).

    Args:
        scenario: the scenario whose ``[tissue]`` and needle zones key the cache.

    Returns:
        The shared ``RKPMModel`` (not to be changed by the caller).
    """
    key = (scenario.tissue, tuple(needle_zones(scenario)))
    model = _MODELS.get(key)
    if model is None:
        model = build_tissue(scenario)
        model.discretization  # noqa: B018 (build it now: the set-up's time)
        _MODELS[key] = model
        while len(_MODELS) > MODEL_CACHE_SIZE:
            _MODELS.popitem(last=False)
    else:
        _MODELS.move_to_end(key)
    return model


def clear_tissue_models() -> None:
    """Forget the tissue models ``tissue_model`` keeps."""
    _MODELS.clear()


class Timer:
    """Wall time (s) accumulated per phase: setup (the tissue model), assembly (residuals,
    moduli and assembled tangents), factorization, solve (triangular solves), matvec (the
    matrix-free tangent products of GMRES), lm (the tip search).

    Attributes:
        totals: seconds per phase name.
    """

    def __init__(self) -> None:
        self.totals: dict[str, float] = {"setup": 0.0, "assembly": 0.0, "factorization": 0.0,
                                         "solve": 0.0, "matvec": 0.0, "lm": 0.0}

    def wrap(self, key: str, fn):
        """``fn`` with its wall time added to ``totals[key]`` at every call.

        Args:
            key: the phase name (a key of ``totals``).
            fn: any callable.

        Returns:
            The timed callable, same arguments and result as ``fn``.
        """
        def timed(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.totals[key] += time.perf_counter() - t
        return timed


class _TimedSolver(SparseSolver):
    """A SparseSolver whose factorize / solve time goes to a ``Timer``."""

    def __init__(self, timer: Timer, backend: str | None, symmetric: bool,
                 single_precision: bool = False):
        super().__init__(backend, symmetric=symmetric, single_precision=single_precision)
        self._timer = timer

    def factorize(self, matrix: sp.csr_matrix) -> None:
        t = time.perf_counter()
        try:
            super().factorize(matrix)
        finally:
            self._timer.totals["factorization"] += time.perf_counter() - t

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        try:
            return super().solve(rhs)
        finally:
            self._timer.totals["solve"] += time.perf_counter() - t


def newton_settings(scenario: Scenario) -> NewtonSettings:
    """The scenario's ``[solver]`` as the one options object Newton takes.

    Args:
        scenario: the scenario (its ``[solver]``; ``backend = "auto"`` becomes None).

    Returns:
        The ``NewtonSettings``.
    """
    spec = scenario.solver
    return NewtonSettings(max_iterations=spec.max_newton_iterations,
                          constraint_tol=spec.constraint_tol_mm,
                          linear_solver=spec.linear_solver,
                          backend=None if spec.backend == "auto" else spec.backend,
                          single_precision_preconditioner=spec.single_precision_preconditioner,
                          exact_krylov_steps=spec.exact_krylov_steps)


class NeedleTissue:
    """A scenario's tissue model and the needle's constants, built once per insertion.

    Forces are per mm of thickness: the paper's per-object friction (N/mm) and cutting
    force (N) divided by ``tissue.thickness_mm``.

    Args:
        scenario: the scenario to insert into.

    Attributes:
        scenario: that scenario.
        timer: the wall time per phase of this insertion (``Timer``).
        model: the shared RKPM tissue (``tissue_model``).
        disc: its discretisation.
        radius: needle radius R, mm.
        step_angle: the needle's rotation per nominal step, rad.
        segment: IS = R * step_angle, the nominal cut length per step, mm.
        turn: the bite's turn sign (-1 clockwise, +1 counter-clockwise).
        thickness: tissue thickness, mm.
        friction: friction per mm of inserted needle, N/mm per mm thickness.
        cutting: cutting force, N per mm thickness.
        settings: Newton's options (``newton_settings``).
        lazy: whether linearisations are lazy (the Krylov path).
        solver: the sparse solver shared by every solve of the insertion.
        centre0: (2,) float, the needle centre at step 0 (bite centre on the top surface),
            mm.
        theta0: the needle angle at step 0, rad (0 clockwise, pi counter-clockwise).
        entry: (2,) float, the entry point (reference), mm.
        smallest_spacing: the model's smallest particle spacing, mm (the bumps' quadrature:
            ``bump_points_per_radius``).

    Raises:
        InputError: the scenario's ``solver.backend`` is not available on this machine.
    """

    def __init__(self, scenario: Scenario):
        started = time.perf_counter()
        self.scenario = scenario
        self.timer = Timer()
        self.model = tissue_model(scenario)
        self.disc: Discretization = self.model.discretization
        self.assemble = self.timer.wrap("assembly", self.disc.assemble)
        self.displacement_gradient = self.timer.wrap("assembly", self.disc.displacement_gradient)
        self.stiffness_from_moduli = self.timer.wrap("assembly", self.disc.stiffness_from_moduli)
        n, t = scenario.needle, scenario.tissue
        self.radius = n.radius_mm
        self.step_angle = n.step_rad
        self.segment = n.radius_mm * n.step_rad  # IS
        self.turn = scenario.bite.turn_sign
        self.thickness = t.thickness_mm
        self.friction = n.friction_N_per_mm / t.thickness_mm  # N/mm per mm thickness
        self.cutting = n.cutting_force_N / t.thickness_mm  # N per mm thickness
        self.settings = newton_settings(scenario)
        #: lazy linearisations (the tangent applied matrix-free, assembled on demand)
        self.lazy = self.settings.linear_solver == "krylov"
        # the Krylov path's preconditioner factors the tangent's symmetric part (the
        # clamp's Petrov-Galerkin term is K's only asymmetry, 1e-3 of its entries)
        try:
            self.solver = _TimedSolver(
                self.timer, self.settings.backend, symmetric=self.disc.symmetric or self.lazy,
                single_precision=self.lazy and self.settings.single_precision_preconditioner)
        except ValueError as exc:  # a backend this machine does not have
            raise InputError(scenario.source, "solver.backend",
                             str(exc)) from None
        self.centre0 = np.array([scenario.bite.centre_x_mm, t.height_mm])
        self.theta0 = 0.0 if self.turn < 0 else math.pi
        self.entry = np.array(scenario.entry_point_mm)
        self.smallest_spacing = float(self.model.particle_spacing.min())
        self.tangent_product = self.timer.wrap("matvec", self.disc.tangent_product)
        self.timer.totals["setup"] += time.perf_counter() - started

    def initial_state(self) -> InsertionState:
        """Step 0: the undeformed tissue, the entry point as the only track point (its
        material point, or its mean over ``NeedleSpec.entry_radius_mm``).

        Returns:
            The ``InsertionState`` of step 0 (zero coefficients, needle at ``centre0`` and
            ``theta0``).
        """
        track = Track.empty(self.disc).with_point(
            self.disc, self.entry, self.held_over(self.entry,
                                                  self.scenario.needle.entry_radius_mm))
        zero = np.zeros((self.disc.n_free, 2))
        return InsertionState(track=track, d_free=zero, multipliers=np.zeros(1),
                              centre=self.centre0.copy(), forces=np.zeros(1), tip_loads=(),
                              turn_rad=self.theta0, theta_rad=self.theta0, history=(zero,))

    def held_over(self, point: np.ndarray, radius_mm: float
                  ) -> tuple[np.ndarray, np.ndarray] | None:
        """The quadrature of a track point held over ``radius_mm`` (``Track.with_point``'s
        ``average``: a cubic B-spline bump cut to the body, ``tip_load_points``).

        Args:
            point: (2,) float, the track point's reference point, mm.
            radius_mm: the bump's radius, mm (<= 0: the material point itself).

        Returns:
            (points (p, 2) mm, weights (p,) summing to 1), or None for the material point.
        """
        if radius_mm <= 0:
            return None
        bumps = self.bump_means(point, radius_mm)
        return bumps.points, bumps.weights

    def bump_means(self, points: np.ndarray, radius_mm: float) -> BumpMeans:
        """The means over bumps of ``radius_mm`` (> 0) around ``points`` ((n, 2) mm), cut to
        the body, on the quadrature of the model's smallest spacing (``held_over``'s)."""
        t = self.scenario.tissue
        return BumpMeans.of(points, radius_mm, t.width_mm, t.height_mm,
                            bump_points_per_radius(radius_mm, self.smallest_spacing))

    def displacement_function(self, d_free: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """The displacement field of free coefficients ``d_free``.

        Args:
            d_free: (n_free, 2) float, mm.

        Returns:
            u(points): (n, 2) reference points, mm -> (n, 2) float displacements, mm.
        """
        d_full = self.disc.expand(d_free)

        def displacement(points: np.ndarray) -> np.ndarray:
            u, _ = self.disc.evaluate(np.atleast_2d(points), d_full)
            return u
        return displacement

    def held_displacement(self, d_free: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """The displacement the needle holds at each point: the field's mean over a bump of
        ``NeedleSpec.track_hold_radius_mm`` around it (``held_over``), or the field itself
        where the track is held at material points. The exit is found and reported on it,
        so that the exit's track constraint starts satisfied.

        Args:
            d_free: (n_free, 2) float, mm.

        Returns:
            u_held(points): (n, 2) reference points, mm -> (n, 2) float displacements, mm.
        """
        displacement = self.displacement_function(d_free)
        radius = self.scenario.needle.track_hold_radius_mm
        if radius <= 0:
            return displacement

        def held(points: np.ndarray) -> np.ndarray:
            bumps = self.bump_means(points, radius)
            return bumps.mean(displacement(bumps.points))
        return held

    def tip_load(self, tip: np.ndarray, index: int) -> TipLoad:
        """The cutting force at track point ``index`` (the tip ``tip``), spread over
        ``needle.cutting_radius_mm`` of material (quadrature: ``bump_points_per_radius``).

        Args:
            tip: (2,) float, the tip's reference point, mm.
            index: its index in the track.

        Returns:
            The ``TipLoad`` of magnitude ``cutting`` (N per mm thickness).
        """
        t = self.scenario.tissue
        radius = self.scenario.needle.cutting_radius_mm
        pts, weights = tip_load_points(tip, radius, t.width_mm, t.height_mm,
                                       per_radius=bump_points_per_radius(
                                           radius, self.smallest_spacing))
        spread_full = self.disc.shape.evaluate(pts).values.T @ weights
        spread = self.disc.reduce(np.column_stack([spread_full, spread_full]))[:, 0]
        return TipLoad(spread, spread_full, index, self.cutting)


# ------------------------------------------------------------------ constraints
@dataclass(frozen=True)
class ConstraintTerms:
    """One constraint set's part of a linearisation (k constraints, n free unknowns).

    ``basis`` E and ``basis_coefficients`` B factor the gradient, U = E B, with E's
    columns constant while the set is (a point's shape-function row on x and on y), so a
    solver can keep K^-1 E; likewise ``low_rank_basis`` for each P column.
    ``curvature`` (V, w): the set's stiffness term sum_i w_i v_i v_i^T, which a lazy
    linearisation applies to vectors and ``add_curvature`` adds to an assembled K. The
    shape and unit of each field is in the comment next to it."""

    gradient: np.ndarray  # U (n, k)
    value: np.ndarray  # g (k,) mm
    coupling: np.ndarray  # C (k, n): its non-symmetric tangent along U
    low_rank_columns: list[np.ndarray]  # P columns (n,)
    low_rank_rows: list[np.ndarray]  # Q rows (n,)
    basis: sp.csc_matrix | None = None  # E (n, p)
    basis_coefficients: sp.csr_matrix | None = None  # B (p, k)
    low_rank_basis: tuple[tuple[sp.csc_matrix, np.ndarray], ...] = ()  # (E_j (n, q), b_j)
    curvature: tuple[np.ndarray | sp.csr_matrix, np.ndarray] | None = None  # (V (n, k), w (k,))
    add_curvature: Callable[[sp.csr_matrix], None] | None = None


def _normal_coefficients(normal: np.ndarray) -> sp.csr_matrix:
    """B (2 m, m) with B[2 i + a, i] = normal[i, a]: E B = U for E = ``Track.component_basis``."""
    m = len(normal)
    # one entry per row: CSR directly (no COO conversion)
    return sp.csr_matrix((np.ascontiguousarray(normal, dtype=float).ravel(),
                          np.repeat(np.arange(m, dtype=np.int32), 2),
                          np.arange(2 * m + 1, dtype=np.int32)), shape=(2 * m, m))


@dataclass(frozen=True)
class NeedleTrack:
    """Track points on the needle's arc (eq. 5), friction along it (eq. 4) and the cutting
    force at the tip (eqs. 8-9).

    g_i = |x_i - O| - R; the force of the needle on the tissue at q_i is F_i t_i - lam_i n_i
    (t_i = turn_sign tau_i), the cutting load magnitude * w t(x_tip). See ``needle`` for the
    linearisation: constraint curvature lam_i / rho_i v_i v_i^T, follower friction
    turn F_i / rho_i u_i v_i^T (into C), follower cutting (low-rank P Q).

    Attributes:
        track: the track points (``Track``).
        centre: (2,) float, the needle centre O, mm.
        radius: the needle radius R, mm.
        turn: the turn sign (-1 clockwise, +1 counter-clockwise).
        forces: (m,) float, friction F_i, N per mm thickness.
        tip_loads: the cutting loads (``TipLoad``, N per mm thickness).
    """

    track: Track
    centre: np.ndarray
    radius: float
    turn: int
    forces: np.ndarray  # F_i (m,) per mm thickness
    tip_loads: tuple[TipLoad, ...]

    @property
    def size(self) -> int:
        """Its number of constraints (multipliers): one per track point."""
        return len(self.track)

    @property
    def force_scale(self) -> float:
        """The friction and cutting loads summed, N per mm thickness."""
        return float(self.forces.sum()) + sum(tl.magnitude for tl in self.tip_loads)

    def state(self, d_free: np.ndarray) -> TrackState:
        """The track at free coefficients ``d_free`` ((n_free, 2) float, mm)."""
        return track_state(self.track.rows, self.track.points, d_free, self.centre,
                           self.track.coo)

    def add_terms(self, residual: np.ndarray, d_free: np.ndarray, lam: np.ndarray
                  ) -> tuple[np.ndarray, ConstraintTerms]:
        """This set's forces added to the residual, and its linearisation terms.

        Args:
            residual: (2 n_free,) float, N per mm thickness.
            d_free: (n_free, 2) float, mm.
            lam: (m,) float, this set's multipliers (normal contact forces), N per mm
                thickness.

        Returns:
            (the new residual, (2 n_free,) float, N per mm thickness; the
            ``ConstraintTerms``).
        """
        turn = self.turn
        ts = self.state(d_free)
        residual = residual - ts.V @ (turn * self.forces) + ts.U @ lam
        cols, rows, low_rank_basis = [], [], []
        for tl in self.tip_loads:
            direction = turn * ts.tangent[tl.point]
            residual -= tl.magnitude * np.outer(tl.spread, direction).ravel()
            cols.append(np.outer(tl.spread, ts.normal[tl.point]).ravel())
            rows.append(turn * tl.magnitude / ts.rho[tl.point] * ts.V[:, tl.point])
            low_rank_basis.append((tl.component_basis, ts.normal[tl.point].copy()))
        weights = lam / ts.rho
        # V = E B_tau, sparse: the lazy tangent's curvature product at a shape-function
        # row's cost per track point (the dense V stays for the assembled tangent)
        v_sparse = self.track.dof_columns(ts.tangent)
        return residual, ConstraintTerms(
            ts.U, ts.rho - self.radius, (turn * self.forces / ts.rho)[:, None] * ts.V.T,
            cols, rows, basis=self.track.component_basis,
            basis_coefficients=_normal_coefficients(ts.normal),
            low_rank_basis=tuple(low_rank_basis), curvature=(v_sparse, weights),
            add_curvature=lambda K: self.track.add_curvature(K, ts.V, weights))

    def needle_forces_on_tissue(self, d_free: np.ndarray, lam: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, TrackState]:
        """The forces of the needle on the tissue.

        Args:
            d_free: (n_free, 2) float, mm.
            lam: (m,) float, the track's multipliers, N per mm thickness.

        Returns:
            (per track point, (m, 2) float, N per mm thickness; the cutting load, (2,)
            float, N per mm thickness; the ``TrackState``).
        """
        ts = self.state(d_free)
        on_track = (self.forces[:, None] * ts.tangent * self.turn - lam[:, None] * ts.normal)
        cutting = sum((tl.magnitude * self.turn * ts.tangent[tl.point] for tl in self.tip_loads),
                      np.zeros(2))
        return on_track, cutting, ts


@dataclass(frozen=True)
class PointHold:
    """Material points X_j held at deformed positions y_j: g = X_j + u(X_j) - y_j (2 per
    point, x then y), e.g. tissue held by a grasper's jaws. Linear in the unknowns: no
    curvature, no coupling. Its multipliers are the holding forces on the tissue (N per mm
    thickness, minus the multiplier per component); their sum is the grasp force.

    Attributes:
        points: (j, 2) float, the held material points (reference), mm.
        rows: (j, n_free) CSR, their shape-function rows on the free unknowns.
        targets: (j, 2) float, their deformed positions, mm.
    """

    points: np.ndarray  # (j, 2) reference
    rows: sp.csr_matrix  # (j, n_free)
    targets: np.ndarray  # (j, 2) deformed positions

    @classmethod
    def of(cls, disc: Discretization, points: np.ndarray, targets: np.ndarray) -> PointHold:
        """The hold of ``points`` ((j, 2) reference, mm) at ``targets`` ((j, 2) deformed,
        mm) on ``disc``."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        rows = disc.reduce_rows(disc.shape.evaluate(points).values).tocsr()
        return cls(points, rows, np.atleast_2d(np.asarray(targets, dtype=float)))

    @property
    def size(self) -> int:
        """Its number of constraints: 2 per held point."""
        return 2 * len(self.points)

    @property
    def force_scale(self) -> float:
        """0: a hold applies no load of its own."""
        return 0.0

    def add_terms(self, residual: np.ndarray, d_free: np.ndarray, lam: np.ndarray
                  ) -> tuple[np.ndarray, ConstraintTerms]:
        """The holding forces added to the residual, and the hold's linearisation terms.

        Args:
            residual: (2 n_free,) float, N per mm thickness.
            d_free: (n_free, 2) float, mm.
            lam: (2 j,) float, the hold's multipliers (x then y per point), N per mm
                thickness.

        Returns:
            (the new residual, (2 n_free,) float; the ``ConstraintTerms``, g in mm).
        """
        n_dof = 2 * self.rows.shape[1]
        coo = self.rows.tocoo()
        U = np.zeros((n_dof, self.size))
        for a in range(2):  # constraint 2j + a is component a of point j
            np.add.at(U, (2 * coo.col + a, 2 * coo.row + a), coo.data)
        g = (self.points + self.rows @ d_free - self.targets).ravel()
        return residual + U @ lam, ConstraintTerms(
            U, g, np.zeros((self.size, n_dof)), [], [], basis=sp.csc_matrix(U),
            basis_coefficients=sp.identity(self.size, format="csr"))

    def holding_forces(self, lam: np.ndarray) -> np.ndarray:
        """The forces of the holder on the tissue.

        Args:
            lam: (2 j,) float, the hold's multipliers, N per mm thickness.

        Returns:
            (j, 2) float, N per mm thickness.
        """
        return -np.asarray(lam).reshape(-1, 2)


Constraint = NeedleTrack | PointHold


def equilibrium_problem(tissue: NeedleTissue, constraints: tuple[Constraint, ...]) -> Problem:
    """The Newton problem of the tissue's equilibrium under ``constraints`` (multipliers
    stacked in their order): R = f_int - f_ext + U lam, g, K + curvature, C, P Q.

    With ``tissue.lazy`` the tangent is not assembled: the linearisation applies it
    matrix-free (``Discretization.tangent_product`` plus each set's curvature) and
    assembles it only when a solver asks (``Linearization.assemble_stiffness``).

    Args:
        tissue: the tissue and its solver settings.
        constraints: the constraint sets (``NeedleTrack``, ``PointHold``).

    Returns:
        ``linearize(x, lam, tangent=True, screen=False) -> Linearization`` with x the free
        coefficients (2 n_free,) mm, interleaved x, y per free particle, and lam the
        stacked multipliers, N per mm thickness.
    """
    disc = tissue.disc
    force_scale = sum(c.force_scale for c in constraints)
    lazy = tissue.lazy

    def linearize(x: np.ndarray, lam: np.ndarray, tangent: bool = True,
                  screen: bool = False) -> Linearization:
        d_free = x.reshape(-1, 2)
        d_full = disc.expand(d_free)
        grad_u = tissue.displacement_gradient(d_full)
        if screen:  # an inverted trial state: rejected before the material and constraints
            why = jacobian_message(*disc.smallest_jacobian(grad_u))
            if why:
                return Linearization(residual=np.full(len(x), np.nan), stiffness=None,
                                     force_scale=max(force_scale, 1e-12), invalid=why)
        asm = tissue.assemble(d_full, tangent, lazy=lazy, grad_u=grad_u)
        residual = asm.internal_force.ravel()
        K = asm.stiffness
        terms = []
        start = 0
        for c in constraints:
            residual, t = c.add_terms(residual, d_free, lam[start:start + c.size])
            terms.append(t)
            start += c.size
        if K is not None:  # an assembled tangent: add each set's curvature to it
            _add_curvatures(K, terms)
        one = len(terms) == 1
        cols = [col for t in terms for col in t.low_rank_columns]
        rows = [row for t in terms for row in t.low_rank_rows]
        lin = Linearization(
            residual=residual, stiffness=K,
            constraint_gradient=terms[0].gradient if one else np.hstack(
                [t.gradient for t in terms]),
            constraint_value=terms[0].value if one else np.concatenate(
                [t.value for t in terms]),
            coupling=terms[0].coupling if one else np.vstack([t.coupling for t in terms]),
            low_rank_columns=np.column_stack(cols) if cols else None,
            low_rank_rows=np.vstack(rows) if rows else None,
            force_scale=max(force_scale, 1e-12), invalid=inversion_message(asm))
        if not (lazy and tangent):
            return lin
        moduli = asm.moduli
        curvatures = [(V, V.T, w)  # a CSC V's transpose is CSR, no copy
                      for V, w in (t.curvature for t in terms if t.curvature is not None)]

        def matvec(v: np.ndarray) -> np.ndarray:
            out = tissue.tangent_product(moduli, v)
            for V, V_t, w in curvatures:
                out += V @ (w * (V_t @ v))
            return out

        def assemble_stiffness() -> sp.csr_matrix:
            return _add_curvatures(tissue.stiffness_from_moduli(moduli), terms)

        lin.matvec = matvec
        lin.assemble_stiffness = assemble_stiffness
        if all(t.basis is not None for t in terms):
            if "basis" not in border:  # E is constant: the same columns for every x
                bases = [t.basis for t in terms] + [e for t in terms
                                                    for e, _ in t.low_rank_basis]
                border["basis"] = sp.hstack(bases, format="csc")
            lin.border_basis = border["basis"]
            lin.border_coefficients = _block_diagonal(
                [t.basis_coefficients for t in terms]
                + [_column(b) for t in terms for _, b in t.low_rank_basis])
        return lin
    border: dict[str, sp.csc_matrix] = {}
    return linearize


def _column(b: np.ndarray) -> sp.csr_matrix:
    """b (p,) as a (p, 1) CSR matrix (its zeros kept: harmless in a product)."""
    p = len(b)
    return sp.csr_matrix((np.asarray(b, dtype=float), np.zeros(p, dtype=np.int32),
                          np.arange(p + 1, dtype=np.int32)), shape=(p, 1))


def _block_diagonal(blocks: list[sp.csr_matrix | np.ndarray]) -> sp.csr_matrix:
    """The block-diagonal CSR matrix of CSR or dense blocks, built from their CSR arrays
    (``sp.block_diag`` converts each block through COO, which is slower)."""
    indptr, indices, data = [np.zeros(1, dtype=np.int64)], [], []
    nnz = r0 = c0 = 0
    for block in blocks:
        b = sp.csr_matrix(block) if not sp.issparse(block) else block.tocsr()
        indptr.append(b.indptr[1:].astype(np.int64) + nnz)
        indices.append(b.indices.astype(np.int64) + c0)
        data.append(b.data)
        nnz += b.nnz
        r0 += b.shape[0]
        c0 += b.shape[1]
    return sp.csr_matrix((np.concatenate(data), np.concatenate(indices),
                          np.concatenate(indptr)), shape=(r0, c0))


def _add_curvatures(K: sp.csr_matrix, terms: list[ConstraintTerms]) -> sp.csr_matrix:
    """K with each constraint set's curvature term added in place (on K's pattern)."""
    for t in terms:
        if t.add_curvature is not None:
            t.add_curvature(K)
    return K


@dataclass(frozen=True)
class Equilibrium:
    """A solved equilibrium.

    Attributes:
        d_free: (n_free, 2) float, free coefficients, mm.
        multipliers: (m + 2 j,) float, the track's normal contact forces then the holds'
            multipliers, N per mm thickness.
        iterations: Newton iterations used (all tries).
    """

    d_free: np.ndarray
    multipliers: np.ndarray
    iterations: int


def solve_equilibrium(tissue: NeedleTissue, previous: InsertionState, track: Track,
                      centre: np.ndarray, forces: np.ndarray, tip_load: TipLoad,
                      guess: np.ndarray | None, where: str, trial: bool = False,
                      holds: tuple[PointHold, ...] = ()) -> Equilibrium:
    """Equilibrium with ``track`` (the previous track plus new points), ``centre`` and the
    friction ``forces`` and cutting ``tip_load``, starting from ``guess`` (then, if Newton
    fails, load stepping from ``previous``: centre, friction and cutting ramped together).

    Args:
        tissue: the tissue, solver and needle constants.
        previous: the last equilibrium (the start of the load stepping).
        track: the track of this step.
        centre: (2,) float, the needle centre O, mm.
        forces: (m,) float, friction F_i per track point, N per mm thickness.
        tip_load: the cutting load at the new tip.
        guess: (n_free, 2) float, the first Newton start, mm; None: load stepping at once.
        where: the error message's prefix (the scenario and the step).
        trial: a planner's trial centre: fewer Newton iterations and load-step halvings,
            so a centre the tissue cannot take is rejected quickly.
        holds: material points held besides the track (a grasp).

    Returns:
        The ``Equilibrium``.

    Raises:
        ConvergenceError: the load stepping failed too (from ``continuation``, naming
            ``where``).
    """
    settings = tissue.settings if not trial else dataclasses.replace(
        tissue.settings, max_iterations=min(8, tissue.settings.max_iterations))
    min_increment = 1.0 / 8 if trial else 1.0 / 1024
    m = len(track)
    n_hold = sum(h.size for h in holds)
    m_prev = len(previous.track)
    prev_lam = previous.multipliers[:m_prev]
    prev_hold = previous.multipliers[m_prev:]
    lam0 = np.concatenate([prev_lam, np.zeros(m - len(prev_lam)),
                           prev_hold if len(prev_hold) == n_hold else np.zeros(n_hold)])
    f_prev = np.concatenate([previous.forces, np.zeros(m - len(previous.forces))])
    x_prev = previous.d_free.ravel()
    length = tissue.scenario.tissue.needle_spacing_mm
    iterations = 0

    def constraints(c: np.ndarray, f: np.ndarray, loads: tuple[TipLoad, ...]):
        return (NeedleTrack(track, c, tissue.radius, tissue.turn, f, loads), *holds)

    if guess is not None:
        res = newton(equilibrium_problem(tissue, constraints(centre, forces, (tip_load,))),
                     guess.ravel(), lam0, settings, tissue.solver, length_scale=length)
        iterations += res.iterations
        if res.converged:
            return Equilibrium(res.x.reshape(-1, 2), res.multipliers, iterations)

    def problem_at(s: float):
        loads = tuple(tl.scaled(1 - s) for tl in previous.tip_loads) + (tip_load.scaled(s),)
        return equilibrium_problem(tissue, constraints((1 - s) * previous.centre + s * centre,
                                                       (1 - s) * f_prev + s * forces, loads))

    res = continuation(problem_at, x_prev, lam0, load_steps=2, settings=settings,
                       solver=tissue.solver, where=where, length_scale=length,
                       min_increment=min_increment)
    iterations += res.newton_iterations
    return Equilibrium(res.x.reshape(-1, 2), res.multipliers, iterations)
