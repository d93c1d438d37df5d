"""Newton-Raphson with a backtracking line search, optional point constraints, and load stepping.

A ``NonlinearProblem`` maps the unknowns x (n,) and the constraint multipliers
lam (m,) to a ``Linearization``:

    R(x, lam) = f_int(x) - f_ext(x) + U(x) lam        (force residual, n; N per mm of
                                                       thickness in the 2D tissue model)
    g(x)                                               (constraint values, m; mm)
    K = dR/dx less U C,  C = coupling (m, n) with dR/dx = K + U C  (see below)

Each Newton iteration solves the saddle-point system

    [ K   U ] [dx]   [-R]
    [ U^T 0 ] [mu] = [-g],       dlam = mu - C dx,

by a Schur complement on the m multipliers (m is small: the needle track):
factor K once, solve K [y, X] = [-R, U], then (U^T X) mu = U^T y + g. The
matrix C carries non-symmetric tangent terms whose force acts along the
constraint normals (follower friction on the needle track, ``stitchsim.insertion``):
they are absorbed exactly into the multiplier update, so the tangent stays
consistent (Newton converges quadratically) without a new sparsity pattern.
Other low-rank tangent terms P Q (k columns, e.g. the follower cutting load
spread around the needle tip) are bordered the same way with nu = Q dx:

    [ K   U  P ] [dx]   [-R]
    [ U^T 0  0 ] [mu] = [-g]
    [ Q   0 -I ] [nu]   [ 0]

Two ways to solve it (``NewtonSettings.linear_solver``):

- ``"direct"``: factor K at every iteration and eliminate the border as above (the
  original path; a factorisation and m + k + 1 solves per iteration).
- ``"krylov"``: GMRES (right-preconditioned, no restart) on the exact bordered system
  above, with K applied matrix-free where the problem offers it
  (``Linearization.matvec``: the linearised internal force, no assembly), preconditioned
  by the same bordered system with a *previous* factorisation K_f in place of K:

      M^-1 r:  y = K_f^-1 r_1,  (B W + D) z_2 = B y - r_2,  z_1 = y - W z_2,

  B = [U^T; Q], D = diag(0, I), W = K_f^-1 [U P]. The border is exact (the current U,
  P, Q), and W is cheap: [U P] = E C with constant columns E (a track point's shape
  function row on x and on y: ``border_basis``) and the current normals in C
  (``border_coefficients``), so K_f^-1 E is solved once per column and factorisation
  (``SparseSolver.solve_cached``). Where K_f = K, M is the system and GMRES stops after
  one iteration; otherwise it pays for K - K_f with a few more single-vector solves. K
  is assembled and refactored only when a solve needed more than
  ``krylov_refactor_iterations`` GMRES iterations (then before the next solve), or did
  not converge in ``krylov_max_iterations`` (then at once, and the solve is repeated).
  GMRES stops at a residual of ``krylov_rtol`` times its right-hand side, or at 10 % of
  the Newton tolerances (force rows N per mm of thickness, constraint rows scaled by
  force_scale / length_scale like the merit below), so an inexact step never stops
  Newton short of them: the convergence test is the same as the direct path's.

Globalisation: a backtracking line search on the merit ||R||^2 + (f / h)^2 ||g||^2
(f = ``Linearization.force_scale``, h = the ``length_scale`` argument; step halving, up to
``max_halvings`` times). Its trial states are linearised with
``screen=True``: a problem may then return, for an inadmissible state (inverted
material), a Linearization with only ``invalid`` set (residual NaN, never read) without
the rest of the work; the step is halved as before. ``continuation`` adds load
stepping: the problem is parametrised by s in [0, 1]; a failed increment is
halved down to ``min_increment``. Failures raise ``ConvergenceError`` naming
the load step, the iteration and the residual; a result never contains NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from stitchsim.errors import ConvergenceError
from stitchsim.rkpm.linalg import SparseSolver


@dataclass
class Linearization:
    """A ``NonlinearProblem``'s linearisation at (x, lam): the residual R, the tangent K,
    the constraints (U, g), the coupling C and the low-rank terms P Q of the module
    docstring. Each field's shape and unit is in the comment next to it.
    """

    residual: np.ndarray  # (n,) N per mm of thickness (plane model)
    #: (n, n) N/mm per mm of thickness; symmetric without a clamp, non-symmetric (but
    #: structurally symmetric) with one (the Petrov-Galerkin edge term, ``discretization``)
    stiffness: sp.csr_matrix | None
    constraint_gradient: np.ndarray | None = None  # U, (n, m)
    constraint_value: np.ndarray | None = None  # g, (m,) mm
    coupling: np.ndarray | None = None  # C, (m, n): dR/dx = K + U C + P Q
    low_rank_columns: np.ndarray | None = None  # P, (n, k)
    low_rank_rows: np.ndarray | None = None  # Q, (k, n)
    force_scale: float = 1.0  # N per mm of thickness, for the relative residual test
    invalid: str = ""  # non-empty: the state is inadmissible (e.g. inverted material)
    #: K v without assembling K ((n,) -> (n,)); None: ``stiffness @ v``
    matvec: Callable[[np.ndarray], np.ndarray] | None = None
    #: assembles K on demand where ``stiffness`` is None (a lazy linearisation)
    assemble_stiffness: Callable[[], sp.csr_matrix] | None = None
    #: E (n, p), constant columns with [U P] = E C; None: E = [U P], C = I
    border_basis: sp.csc_matrix | None = None
    border_coefficients: sp.csr_matrix | None = None  # C (p, m + k)

    def tangent_matrix(self) -> sp.csr_matrix:
        """K (n, n), N/mm per mm of thickness, assembled now if the linearisation is lazy
        (then kept).

        Raises:
            ValueError: the linearisation has neither ``stiffness`` nor
                ``assemble_stiffness``.
        """
        if self.stiffness is None:
            if self.assemble_stiffness is None:
                raise ValueError("the linearisation has no tangent")
            self.stiffness = self.assemble_stiffness()
        return self.stiffness

    def apply_stiffness(self, v: np.ndarray) -> np.ndarray:
        """K v, matrix-free where ``matvec`` is given.

        Args:
            v: (n,) float, in the units of the unknowns x (mm in the tissue model).

        Returns:
            (n,) float, in the units of the residual (N per mm of thickness in the tissue
            model).
        """
        if self.matvec is not None:
            return self.matvec(v)
        return self.tangent_matrix() @ v


@dataclass(frozen=True)
class NewtonSettings:
    """The solver's options, one object from the scenario's ``[solver]`` to Newton.

    Attributes:
        max_iterations: Newton iterations per solve before it is reported as not converged.
        residual_rtol: ||R|| <= residual_rtol * force_scale converges (dimensionless,
            relative to ``Linearization.force_scale``).
        residual_atol: or ||R|| <= residual_atol, N per mm of thickness.
        constraint_tol: and max |g| <= constraint_tol, mm.
        max_halvings: step halvings of the backtracking line search before it fails.
        line_search: test the merit decrease (False: take the first admissible step).
        linear_solver: "krylov" (GMRES on the exact tangent, preconditioned by a reused
            factorisation, the default) or "direct" (a factorisation every iteration); see
            the module docstring.
        backend: the sparse factorisation, "pardiso" or "superlu", None for the fastest
            available (``linalg.default_backend``).
        single_precision_preconditioner: the Krylov path factors its preconditioner in
            single precision (PARDISO only; about 1e-5 relative, which a preconditioner
            needs no better).
        krylov_rtol: GMRES residual / right-hand side at the first iteration and at most
            (dimensionless); later ones follow Eisenstat-Walker (see ``_forcing``).
        krylov_max_iterations: GMRES iterations before the factorisation is refreshed and
            the solve repeated.
        krylov_refactor_iterations: a solve that needed more GMRES iterations than this
            refactors before the next solve.
        exact_krylov_steps: every Krylov step solved to ``EXACT_FORCING`` instead of the
            Eisenstat-Walker tolerance (slower; for solves whose line search stalls along
            inexact steps, which need not descend the merit).

    Raises:
        ValueError: ``linear_solver`` or ``backend`` is not one of the names above.
    """

    max_iterations: int = 30
    residual_rtol: float = 1e-10  # ||R|| <= rtol * force_scale
    residual_atol: float = 1e-13  # N per mm of thickness
    constraint_tol: float = 1e-9  # mm, max |g|
    max_halvings: int = 6
    line_search: bool = True
    linear_solver: str = "krylov"
    backend: str | None = None
    single_precision_preconditioner: bool = True
    #: GMRES residual / right-hand side at the first iteration and at most; later ones
    #: follow Eisenstat-Walker (see ``_forcing``)
    krylov_rtol: float = 1e-2
    krylov_max_iterations: int = 30  # then refactor and solve again
    krylov_refactor_iterations: int = 8  # a solve that needed more: refactor before the next
    exact_krylov_steps: bool = False

    def __post_init__(self) -> None:
        if self.linear_solver not in ("direct", "krylov"):
            raise ValueError(f"linear_solver must be 'direct' or 'krylov', got "
                             f"{self.linear_solver!r}")
        if self.backend not in (None, "pardiso", "superlu"):
            raise ValueError(f"backend must be 'pardiso', 'superlu' or None, got "
                             f"{self.backend!r}")


@dataclass
class NewtonResult:
    """What ``newton`` ends with (converged or not).

    Attributes:
        x: (n,) float, the last accepted unknowns (the tissue model's: displacement
            coefficients, mm).
        multipliers: (m,) float, the last accepted constraint multipliers, in the units of
            the residual (N per mm of thickness in the tissue model).
        iterations: Newton iterations taken.
        residual_history: ||R|| per accepted iterate, starting with x0's.
        converged: whether the tolerances of ``NewtonSettings`` were met.
        message: "converged", or why it stopped.
    """

    x: np.ndarray
    multipliers: np.ndarray
    iterations: int
    residual_history: list[float] = field(default_factory=list)  # ||R|| per iterate
    converged: bool = True
    message: str = ""


#: problem(x, lam, tangent, screen=False) -> Linearization (``screen``: see the module
#: docstring's line search)
Problem = Callable[..., Linearization]


def _merit(lin: Linearization, length_scale: float) -> float:
    value = float(lin.residual @ lin.residual)
    if lin.constraint_value is not None and len(lin.constraint_value):
        value += float(lin.constraint_value @ lin.constraint_value) * (lin.force_scale
                                                                        / length_scale) ** 2
    return value


def _converged(lin: Linearization, settings: NewtonSettings) -> bool:
    r_ok = np.linalg.norm(lin.residual) <= max(settings.residual_rtol * lin.force_scale,
                                               settings.residual_atol)
    g = lin.constraint_value
    g_ok = g is None or len(g) == 0 or np.max(np.abs(g)) <= settings.constraint_tol
    return bool(r_ok and g_ok)


def newton(
    problem: Problem,
    x0: np.ndarray,
    lam0: np.ndarray | None = None,
    settings: NewtonSettings = NewtonSettings(),
    solver: SparseSolver | None = None,
    length_scale: float = 1.0,
) -> NewtonResult:
    """Solve R(x, lam) = 0, g(x) = 0 from (x0, lam0) by Newton with a line search.

    Never raises on non-convergence: the result says ``converged=False`` with a message
    (``continuation`` decides).

    Args:
        problem: ``problem(x, lam, tangent, screen=False) -> Linearization`` (``Problem``).
        x0: (n,) float, the starting unknowns (in the tissue model: displacement
            coefficients, mm).
        lam0: (m,) float, the starting multipliers (units of the residual: N per mm of
            thickness in the tissue model); None: no multipliers (zeros(0)).
        settings: tolerances, line search and linear solver.
        solver: the sparse solver whose factorisation is reused across iterations (and
            across calls, on the Krylov path); None: a new non-symmetric ``SparseSolver``.
        length_scale: h of the merit ||R||^2 + (f / h)^2 ||g||^2, in the units of g (mm in
            the tissue model: the particle spacing).

    Returns:
        The ``NewtonResult``: the last accepted (x, lam), iterations, ||R|| history, and
        whether it converged.
    """
    solver = solver or SparseSolver(symmetric=False)
    x = np.array(x0, dtype=float)
    lam = np.zeros(0) if lam0 is None else np.array(lam0, dtype=float)
    lin = problem(x, lam, True)
    history = [float(np.linalg.norm(lin.residual))]
    merits: list[float] = []  # sqrt of the merit at each iterate that took a step
    eta = settings.krylov_rtol
    for iteration in range(settings.max_iterations + 1):
        if lin.invalid:
            return NewtonResult(x, lam, iteration, history, False, lin.invalid)
        if not (np.all(np.isfinite(lin.residual))
                and (lin.constraint_value is None or np.all(np.isfinite(lin.constraint_value)))):
            return NewtonResult(x, lam, iteration, history, False, "non-finite residual")
        if _converged(lin, settings):
            return NewtonResult(x, lam, iteration, history, True, "converged")
        if iteration == settings.max_iterations:
            break
        merit0 = _merit(lin, length_scale)
        merits.append(float(np.sqrt(merit0)))
        try:
            if settings.linear_solver == "krylov":
                eta = (EXACT_FORCING if settings.exact_krylov_steps
                       else _forcing(settings, merits, eta))
                dx, dlam = _krylov_step(lin, solver, settings, length_scale, eta)
            else:
                dx, dlam = _kkt_step(lin, solver)
        except (np.linalg.LinAlgError, FloatingPointError, RuntimeError) as exc:
            return NewtonResult(x, lam, iteration, history, False, f"linear solve failed: {exc}")
        if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dlam))):
            return NewtonResult(x, lam, iteration, history, False, "non-finite Newton step")
        alpha = 1.0
        for _ in range(settings.max_halvings + 1):
            trial = problem(x + alpha * dx, lam + alpha * dlam, True, screen=True)
            ok = not trial.invalid and np.all(np.isfinite(trial.residual))
            if ok and (not settings.line_search or _merit(trial, length_scale)
                       <= (1.0 - 1e-4 * alpha) * merit0 or _converged(trial, settings)):
                break
            alpha *= 0.5
        else:
            why = trial.invalid or f"residual {history[-1]:.3e}"
            return NewtonResult(x, lam, iteration, history, False, f"line search failed ({why})")
        x = x + alpha * dx
        lam = lam + alpha * dlam
        lin = trial
        history.append(float(np.linalg.norm(lin.residual)))
    return NewtonResult(x, lam, settings.max_iterations, history, False,
                        f"no convergence in {settings.max_iterations} iterations "
                        f"(residual {history[-1]:.3e})")


#: The GMRES tolerance of every Newton step with ``NewtonSettings.exact_krylov_steps``.
EXACT_FORCING = 1e-10


def _kkt_step(lin: Linearization, solver: SparseSolver) -> tuple[np.ndarray, np.ndarray]:
    solver.factorize(lin.tangent_matrix())
    U = lin.constraint_gradient
    if U is None or U.shape[1] == 0:
        return solver.solve(-lin.residual), np.zeros(0)
    m = U.shape[1]
    P, Q = lin.low_rank_columns, lin.low_rank_rows
    border_cols = U if P is None else np.column_stack([U, P])
    border_rows = U.T if P is None else np.vstack([U.T, Q])
    k = border_cols.shape[1] - m
    sol = solver.solve(np.column_stack([-lin.residual, border_cols]))
    y, X = sol[:, 0], sol[:, 1:]
    schur = border_rows @ X
    schur[m:, m:] += np.eye(k)  # - D with D = diag(0, -I)
    rhs2 = border_rows @ y
    rhs2[:m] += lin.constraint_value
    z = np.linalg.solve(schur, rhs2)
    dx = y - X @ z
    mu = z[:m]
    dlam = mu if lin.coupling is None else mu - lin.coupling @ dx
    return dx, dlam


def _forcing(settings: NewtonSettings, merits: list[float], previous: float) -> float:
    """The relative GMRES tolerance eta_k of Newton iteration k (Eisenstat & Walker 1996,
    choice 2): eta_0 = krylov_rtol, eta_k = 0.9 (f_k / f_{k-1})^2 with the safeguard
    eta_k >= 0.9 eta_{k-1}^2 where that exceeds 0.1, and eta_k <= krylov_rtol (f: the
    square root of the merit). An early step is solved no better than the nonlinearity
    lets it count; near the solution eta falls quadratically, so Newton stays quadratic.
    (The absolute floor of ``_krylov_step`` decides the last steps.)"""
    if len(merits) < 2 or merits[-2] <= 0:
        return settings.krylov_rtol
    eta = 0.9 * (merits[-1] / merits[-2]) ** 2
    if 0.9 * previous**2 > 0.1:
        eta = max(eta, 0.9 * previous**2)
    return min(settings.krylov_rtol, eta)


def _border(lin: Linearization) -> tuple[np.ndarray, np.ndarray, int]:
    """(border columns [U P] (n, m + k), border rows [U^T; Q] (m + k, n), m)."""
    U = lin.constraint_gradient
    m = 0 if U is None else U.shape[1]
    n = len(lin.residual)
    P, Q = lin.low_rank_columns, lin.low_rank_rows
    cols = [c for c in (U, P) if c is not None and c.shape[1]]
    rows = [r for r in (None if U is None else U.T, Q) if r is not None and r.shape[0]]
    return (np.column_stack(cols) if cols else np.zeros((n, 0)),
            np.vstack(rows) if rows else np.zeros((0, n)), m)


class _Border:
    """The border of the bordered system: columns [U P] (n, m + k) and rows [U^T; Q]
    (m + k, n), applied to vectors or matrices. With a factored border ([U P] = E C,
    ``Linearization.border_basis``) the columns are applied as E (C z) and U^T as
    C_U^T (E^T z): E has a shape-function row's few nonzeros per column, so this is a
    fraction of the dense products (n (m + k) each, 4 per GMRES iteration)."""

    def __init__(self, lin: Linearization):
        U = lin.constraint_gradient
        self.m = 0 if U is None else U.shape[1]
        self.n = len(lin.residual)
        self.factored = lin.border_basis is not None and lin.border_coefficients is not None
        if self.factored:
            # as given (CSC E, CSR C) and their transposes (views): no conversions
            self.E, self.E_t = lin.border_basis, lin.border_basis.T
            self.C, self.C_t = lin.border_coefficients, lin.border_coefficients.T
            self.size = self.C.shape[1]
            Q = lin.low_rank_rows
            self.Q = None if Q is None or Q.shape[0] == 0 else np.asarray(Q)
        else:
            self.cols, self.rows, _ = _border(lin)
            self.size = self.cols.shape[1]
        self.k = self.size - self.m

    def columns(self, z: np.ndarray) -> np.ndarray:
        """[U P] z."""
        if self.factored:
            return self.E @ (self.C @ z)
        return self.cols @ z

    def rows_times(self, v: np.ndarray) -> np.ndarray:
        """[U^T; Q] v for v (n,) or (n, j)."""
        if not self.factored:
            return self.rows @ v
        out = self.C_t @ (self.E_t @ v)  # [U^T; P^T] v
        if self.k:
            out[self.m:] = self.Q @ v
        return out


def _krylov_step(lin: Linearization, solver: SparseSolver, settings: NewtonSettings,
                 length_scale: float, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """The Newton step (dx, dlam) by preconditioned GMRES (see the module docstring)."""
    n = len(lin.residual)
    border = _Border(lin)
    m, k = border.m, border.k
    g = np.zeros(0) if lin.constraint_value is None else lin.constraint_value
    # rows scaled like the merit: force rows as they are, constraint rows by f / h
    scale = np.concatenate([np.ones(n), np.full(m, lin.force_scale / length_scale),
                            np.ones(k)])
    b = np.concatenate([-lin.residual, -g, np.zeros(k)]) * scale
    r_tol = max(settings.residual_rtol * lin.force_scale, settings.residual_atol)
    floor = 0.1 * min(r_tol, settings.constraint_tol * lin.force_scale / length_scale)
    tol = max(eta * float(np.linalg.norm(b)), floor)
    d_border = np.concatenate([np.zeros(m), np.ones(k)])

    def apply_system(z: np.ndarray) -> np.ndarray:
        z1, z2 = z[:n], z[n:]
        top = lin.apply_stiffness(z1) + border.columns(z2)
        return np.concatenate([top, border.rows_times(z1) - d_border * z2]) * scale

    def preconditioner():
        if border.size == 0:
            return lambda r: solver.solve(r / scale)
        if border.factored:
            W = solver.solve_cached_combination(lin.border_basis, lin.border_coefficients)
        else:
            W = solver.solve_cached(sp.csc_matrix(border.cols))
        schur = border.rows_times(W)
        schur[m:, m:] += np.eye(k)
        schur_lu = _lu_factor(schur)

        def apply(r: np.ndarray) -> np.ndarray:
            r = r / scale
            y = solver.solve(r[:n])
            z2 = _lu_solve(schur_lu, border.rows_times(y) - r[n:])
            return np.concatenate([y - W @ z2, z2])
        return apply

    def refactor() -> None:
        K = lin.tangent_matrix()
        if solver.symmetric:  # the symmetric part: a preconditioner needs no more
            solver.factorize_symmetric_part(K)
        else:
            solver.factorize(K)

    if solver.needs_factor:
        refactor()
    z, its, ok = _gmres(apply_system, preconditioner(), b, tol,
                        settings.krylov_max_iterations)
    if not ok:  # the factorisation is too stale: refactor with this tangent, solve again
        refactor()
        z, more, ok = _gmres(apply_system, preconditioner(), b, tol,
                             settings.krylov_max_iterations)
        its += more
        if not ok:
            raise RuntimeError(f"GMRES did not converge in {settings.krylov_max_iterations} "
                               "iterations with a fresh factorisation")
    elif its > settings.krylov_refactor_iterations:
        solver.needs_factor = True
    solver.krylov_iterations += its
    solver.krylov_solves += 1
    dx, mu = z[:n], z[n:n + m]
    dlam = mu if lin.coupling is None else mu - lin.coupling @ dx
    return dx, dlam


def _lu_factor(a: np.ndarray):
    return sla.lu_factor(a, check_finite=False)


def _lu_solve(lu, b: np.ndarray) -> np.ndarray:
    return sla.lu_solve(lu, b, check_finite=False)


def _gmres(apply_a: Callable[[np.ndarray], np.ndarray],
           apply_m: Callable[[np.ndarray], np.ndarray], b: np.ndarray, tol: float,
           max_iterations: int) -> tuple[np.ndarray, int, bool]:
    """Right-preconditioned GMRES from x = 0, no restart: x = M^-1 V y minimising
    ||b - A x||_2 over the Krylov space (Arnoldi with classical Gram-Schmidt, applied
    twice; Givens rotations). Returns (x, iterations, ||b - A x|| <= tol)."""
    beta = float(np.linalg.norm(b))
    if beta <= tol:
        return np.zeros_like(b), 0, True
    # rows are written before they are read (V[j + 1] only when the loop goes on)
    V = np.empty((max_iterations + 1, len(b)))
    Z = np.empty((max_iterations, len(b)))
    H = np.zeros((max_iterations + 1, max_iterations))
    cs, sn = np.zeros(max_iterations), np.zeros(max_iterations)
    rhs = np.zeros(max_iterations + 1)
    rhs[0] = beta
    V[0] = b / beta
    done, j = False, 0
    for j in range(max_iterations):
        Z[j] = apply_m(V[j])
        w = apply_a(Z[j])
        h = V[:j + 1] @ w
        w -= h @ V[:j + 1]
        h2 = V[:j + 1] @ w
        w -= h2 @ V[:j + 1]
        H[:j + 1, j] = h + h2
        H[j + 1, j] = np.linalg.norm(w)
        breakdown = not H[j + 1, j] > 0  # the Krylov space holds the solution
        if not breakdown:
            V[j + 1] = w / H[j + 1, j]
        for i in range(j):
            a, c = H[i, j], H[i + 1, j]
            H[i, j], H[i + 1, j] = cs[i] * a + sn[i] * c, -sn[i] * a + cs[i] * c
        r = float(np.hypot(H[j, j], H[j + 1, j]))
        cs[j], sn[j] = (1.0, 0.0) if r == 0 else (H[j, j] / r, H[j + 1, j] / r)
        H[j, j], H[j + 1, j] = r, 0.0
        rhs[j + 1] = -sn[j] * rhs[j]
        rhs[j] = cs[j] * rhs[j]
        if abs(rhs[j + 1]) <= tol or breakdown:
            done = True
            break
    size = j + 1
    y = sla.solve_triangular(H[:size, :size], rhs[:size], check_finite=False)
    x = y @ Z[:size]
    return x, size, done or abs(rhs[size]) <= tol


@dataclass
class ContinuationResult:
    """The converged end (s = 1) of ``continuation``.

    Attributes:
        x: (n,) float, the solution at s = 1 (the tissue model's: displacement
            coefficients, mm).
        multipliers: (m,) float, its constraint multipliers (N per mm of thickness in the
            tissue model).
        newton_iterations: Newton iterations over all increments, failed tries included.
        increments: converged load increments.
        residual_histories: ||R|| per iterate, one list per converged increment.
    """

    x: np.ndarray
    multipliers: np.ndarray
    newton_iterations: int  # total over all increments
    increments: int
    residual_histories: list[list[float]]


def continuation(
    problem_at: Callable[[float], Problem],
    x0: np.ndarray,
    lam0: np.ndarray | None = None,
    load_steps: int = 1,
    settings: NewtonSettings = NewtonSettings(),
    solver: SparseSolver | None = None,
    min_increment: float = 1.0 / 1024,
    where: str = "",
    length_scale: float = 1.0,
    predictor: bool = True,
) -> ContinuationResult:
    """Follow problem_at(s) from s = 0 (solved by x0) to s = 1 in ``load_steps`` increments.

    A failed increment is halved (down to ``min_increment``); each converged
    increment's solution, extrapolated linearly from the last two, starts the next.

    Args:
        problem_at: the problem at load factor s (dimensionless, in [0, 1]).
        x0: (n,) float, the solution at s = 0 (the tissue model's: displacement
            coefficients, mm).
        lam0: (m,) float, its multipliers (N per mm of thickness in the tissue model);
            None: no multipliers.
        load_steps: equal increments of s to start with (>= 1).
        settings: Newton's options (``newton``).
        solver: the sparse solver shared by all increments; None: a new non-symmetric
            ``SparseSolver``.
        min_increment: smallest increment of s a failed one may be halved to
            (dimensionless).
        where: prefix of the error message (e.g. "tissue solve").
        length_scale: h of Newton's merit, in the units of g (mm in the tissue model).
        predictor: start each increment from the linear extrapolation of the last two
            solutions (and retry from the last solution if that fails); False: from the
            last solution.

    Returns:
        The ``ContinuationResult`` at s = 1.

    Raises:
        ValueError: ``load_steps`` < 1.
        ConvergenceError: an increment failed with its size already below twice
            ``min_increment``; the message names the load step, the load factors, the
            Newton iteration and the residual.
    """
    if load_steps < 1:
        raise ValueError("load_steps must be >= 1")
    solver = solver or SparseSolver(symmetric=False)
    s, ds = 0.0, 1.0 / load_steps
    x = np.array(x0, dtype=float)
    lam = np.zeros(0) if lam0 is None else np.array(lam0, dtype=float)
    prev: tuple[float, np.ndarray] | None = None
    total_iterations = 0
    increments = 0
    histories: list[list[float]] = []
    while s < 1.0 - 1e-12:
        target = min(1.0, s + ds)
        guess = x
        if predictor and prev is not None:
            s_prev, x_prev = prev
            guess = x + (x - x_prev) * (target - s) / (s - s_prev)
        result = newton(problem_at(target), guess, lam, settings, solver, length_scale)
        total_iterations += result.iterations
        if not result.converged and predictor and prev is not None:
            result = newton(problem_at(target), x, lam, settings, solver, length_scale)
            total_iterations += result.iterations
        if result.converged:
            prev = (s, x)
            s, x, lam = target, result.x, result.multipliers
            increments += 1
            histories.append(result.residual_history)
            continue
        if ds / 2 < min_increment:
            step_no = increments + 1
            raise ConvergenceError(
                f"{where + ': ' if where else ''}load step {step_no} (load factor {s:.4g} -> "
                f"{target:.4g}): {result.message} at Newton iteration {result.iterations}, "
                f"residual {result.residual_history[-1]:.3e} N; increment already halved to "
                f"{ds:.3g}"
            )
        ds /= 2
    return ContinuationResult(x, lam, total_iterations, increments, histories)
