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
constraint normals (follower friction on the needle track, ``insertion.py``):
they are absorbed exactly into the multiplier update, so the tangent stays
consistent (Newton converges quadratically) without a new sparsity pattern.
Other low-rank tangent terms P Q (k columns, e.g. the follower cutting load
spread around the needle tip) are bordered the same way with nu = Q dx:

    [ K   U  P ] [dx]   [-R]
    [ U^T 0  0 ] [mu] = [-g]
    [ Q   0 -I ] [nu]   [ 0]

Globalisation: a backtracking line search on the merit ||R||^2 + ||g||^2 / h^2
(step halving, up to ``max_halvings`` times). ``continuation`` adds load
stepping: the problem is parametrised by s in [0, 1]; a failed increment is
halved down to ``min_increment``. Failures raise ``ConvergenceError`` naming
the load step, the iteration and the residual; a result never contains NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from stitchsim.errors import ConvergenceError
from stitchsim.rkpm.linalg import SparseSolver


@dataclass
class Linearization:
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


@dataclass(frozen=True)
class NewtonSettings:
    max_iterations: int = 30
    residual_rtol: float = 1e-10  # ||R|| <= rtol * force_scale
    residual_atol: float = 1e-13  # N per mm of thickness
    constraint_tol: float = 1e-9  # mm, max |g|
    max_halvings: int = 6
    line_search: bool = True


@dataclass
class NewtonResult:
    x: np.ndarray
    multipliers: np.ndarray
    iterations: int
    residual_history: list[float] = field(default_factory=list)  # ||R|| per iterate
    converged: bool = True
    message: str = ""


Problem = Callable[[np.ndarray, np.ndarray, bool], Linearization]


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
    """Solve R(x, lam) = 0, g(x) = 0 from (x0, lam0). Never raises on non-convergence:
    the result says ``converged=False`` with a message (``continuation`` decides)."""
    solver = solver or SparseSolver(symmetric=False)
    x = np.array(x0, dtype=float)
    lam = np.zeros(0) if lam0 is None else np.array(lam0, dtype=float)
    lin = problem(x, lam, True)
    history = [float(np.linalg.norm(lin.residual))]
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
        try:
            dx, dlam = _kkt_step(lin, solver)
        except (np.linalg.LinAlgError, FloatingPointError, RuntimeError) as exc:
            return NewtonResult(x, lam, iteration, history, False, f"linear solve failed: {exc}")
        if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dlam))):
            return NewtonResult(x, lam, iteration, history, False, "non-finite Newton step")
        merit0 = _merit(lin, length_scale)
        alpha = 1.0
        for _ in range(settings.max_halvings + 1):
            trial = problem(x + alpha * dx, lam + alpha * dlam, True)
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


def _kkt_step(lin: Linearization, solver: SparseSolver) -> tuple[np.ndarray, np.ndarray]:
    solver.factorize(lin.stiffness)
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


@dataclass
class ContinuationResult:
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
