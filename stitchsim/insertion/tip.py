"""The new tip point (the paper's eq. 10), found by Newton's method or Levenberg-Marquardt.

    C(X) = (|X + u(X) - O| - R)^2 + (|X - X_prev| - IS)^2

X (reference, mm) is the material point at reference distance IS (the cut length of
the step) from the previous tip X_prev whose deformed position lies on the needle
circle (centre O, radius R) of the current state. ``scipy.optimize.least_squares``
(``method="lm"``) with the exact Jacobian from the deformation gradient, started from
eq. 11 (``needle.initial_tip_guess``). Where that start is close (the root within half a
cut length), Newton's method on the same two equations and Jacobian finds the same root
first, in fewer evaluations of u and F.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import least_squares

from stitchsim.errors import ConvergenceError
from stitchsim.insertion.problem import NeedleTissue
from stitchsim.insertion.state import InsertionState
from stitchsim.needle import initial_tip_guess

#: When LM stalls, restarts from the guess's direction turned by +-k RESTART_DEGREES,
#: k = 1 ... RESTARTS (the cut direction is within 60 degrees of eq. 11's).
RESTART_DEGREES = 15.0
RESTARTS = 4


def find_new_tip(tissue: NeedleTissue, state: InsertionState, turn_new: float,
                 base: np.ndarray | None = None, segment: float | None = None,
                 guess: np.ndarray | None = None) -> np.ndarray:
    """The point at reference distance R |turn_new - turn| (or ``segment``) from the last
    tip (or ``base``) whose deformed position lies on the needle circle of ``state``.

    Where Levenberg-Marquardt steps outside every particle's support, eq. 10 is solved again
    with the trials kept in the block: its root, or the point just past the block's edge
    where the root lies beyond it (the loop ends the step there). The starting guess is
    never returned as a root.

    Args:
        tissue: the tissue (its discretisation and needle radius R).
        state: the current equilibrium (its coefficients, centre O, track and turn).
        turn_new: the new rotation count, rad: the cut length is R |turn_new - turn|.
        base: (2,) float, the point to measure from (reference, mm); None: the last tip.
        segment: the cut length, mm; None: R |turn_new - turn|.
        guess: (2,) float, the start (reference, mm); None: eq. 11
            (``needle.initial_tip_guess``).

    Returns:
        (2,) float, the new tip's reference point X, mm.

    Raises:
        ConvergenceError: LM ends with a residual > 1e-8 mm or fails otherwise (e.g.
            non-finite residuals).
    """
    disc = tissue.disc
    prev_tip = base if base is not None else state.track.points[-1]
    if guess is None:
        guess = initial_tip_guess(prev_tip, state.turn_rad, turn_new, tissue.radius)
    d_full = disc.expand(state.d_free)
    centre = state.centre
    radius = tissue.radius
    if segment is None:
        segment = radius * abs(turn_new - state.turn_rad)

    last: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    #: the points where the RK evaluation refused (outside the particles' supports)
    refused: list[np.ndarray] = []

    def evaluate(X):
        """u and F at X; LM asks for the Jacobian where it evaluated the residual, so the
        last point's are kept (u is the same with or without the gradients)."""
        key = X.tobytes()
        if key not in last:
            last.clear()
            try:
                u, F = disc.evaluate(X[None, :], d_full, gradients=True)
            except ValueError:
                refused.append(np.array(X, dtype=float))  # no shape functions there
                raise
            last[key] = (u, F)
        return last[key]

    def residual(X):
        u, _ = evaluate(X)
        return np.array([np.linalg.norm(X + u[0] - centre) - radius,
                         np.linalg.norm(X - prev_tip) - segment])

    def jacobian(X):
        u, F = evaluate(X)
        rel = X + u[0] - centre
        d = X - prev_tip
        return np.vstack([rel @ F[0] / np.linalg.norm(rel), d / np.linalg.norm(d)])

    def solve(start: np.ndarray):
        return least_squares(residual, start, jac=jacobian, method="lm", xtol=1e-14,
                             ftol=1e-14, gtol=1e-14)

    # the track point before the last tip lies on the circle at distance IS from it: a root
    # of eq. 10 that turns the cut back onto the track (the cut may turn sharply in the
    # reference configuration where the tissue rotates, so only that root is excluded)
    points = state.track.points
    behind = points[-2] if base is None and len(points) > 1 else None

    def ahead(x: np.ndarray) -> bool:
        return behind is None or bool(np.linalg.norm(x - behind) > 0.5 * segment)

    def is_root(sol) -> bool:
        """A root of eq. 10 that does not go back to the track point behind the last tip."""
        return bool(np.max(np.abs(sol.fun)) <= 1e-8 and ahead(sol.x))

    def search() -> np.ndarray:
        found = _newton_root(residual, jacobian, guess, segment)
        if found is not None and ahead(found):
            return found
        refused.clear()
        try:
            sol = solve(guess)
        except ValueError as exc:
            # LM's step left the tissue (no shape functions there): the tip leaves it on
            # the way to that point, and the loop ends the step on it. Any other failure
            # (e.g. non-finite residuals) is no root of eq. 10.
            if refused:
                bounded = _bounded_root(tissue, residual, jacobian, guess)
                if bounded is not None:
                    return bounded
            raise ConvergenceError(
                f"{tissue.scenario.source}: step {len(state.track)}: new tip point "
                f"(eq. 10) not found by Levenberg-Marquardt ({exc})") from None
        if not is_root(sol):
            # LM stalled in a local minimum of C (a strongly distorted pull-back of the
            # circle), or found the root behind the last tip (the track point before it is
            # on the circle at distance IS too): start again from points at distance IS
            # around the last tip, nearest the guess first
            step = guess - prev_tip
            angles = [a for k in range(1, RESTARTS + 1) for a in (k, -k)]
            for angle in np.radians(RESTART_DEGREES) * np.array(angles, dtype=float):
                c, s = np.cos(angle), np.sin(angle)
                start = prev_tip + segment * np.array([c * step[0] - s * step[1],
                                                       s * step[0] + c * step[1]]) / max(
                    np.linalg.norm(step), 1e-300)
                try:
                    retry = solve(start)
                except ValueError:
                    continue
                if is_root(retry):
                    sol = retry
                    break
        if np.max(np.abs(sol.fun)) > 1e-8:
            raise ConvergenceError(
                f"{tissue.scenario.source}: step {len(state.track)}: new tip point "
                f"(eq. 10) not found by Levenberg-Marquardt, residual "
                f"{np.abs(sol.fun).max():.3e} mm")
        if not is_root(sol):
            raise ConvergenceError(
                f"{tissue.scenario.source}: step {len(state.track)}: new tip point "
                "(eq. 10): Levenberg-Marquardt finds only the track point behind the last "
                f"tip (at {np.round(sol.x, 4)} mm), no root ahead of it")
        return sol.x

    t = time.perf_counter()
    try:
        return search()
    finally:
        tissue.timer.totals["lm"] += time.perf_counter() - t


def _bounded_root(tissue: NeedleTissue, residual, jacobian, guess: np.ndarray
                  ) -> np.ndarray | None:
    """Eq. 10 solved with the trials kept in the block [0, W] x [0, H] (trust-region
    reflective, where LM's steps left the tissue): its root, or, where the least-squares
    minimum lies on the block's edge with a residual left (the root is beyond it: the tip
    leaves the tissue on this step), that edge point, or None."""
    sc = tissue.scenario.tissue
    lower, upper = np.zeros(2), np.array([sc.width_mm, sc.height_mm])
    start = np.clip(guess, lower, upper)
    try:
        sol = least_squares(residual, start, jac=jacobian, method="trf", bounds=(lower, upper),
                            xtol=1e-14, ftol=1e-14, gtol=1e-14)
    except ValueError:
        return None
    if np.max(np.abs(sol.fun)) <= 1e-8:
        return sol.x
    on_edge = np.isclose(sol.x, lower, atol=1e-9) | np.isclose(sol.x, upper, atol=1e-9)
    if not on_edge.any():
        return None
    out = sol.x.copy()
    # just beyond the edge, so the loop sees the tip leave (through the top: breakthrough)
    out[on_edge & np.isclose(sol.x, upper, atol=1e-9)] += 1e-9
    out[on_edge & np.isclose(sol.x, lower, atol=1e-9)] -= 1e-9
    return out


#: Newton's iterations for eq. 10 before Levenberg-Marquardt takes over.
NEWTON_MAX_ITERATIONS = 8


def _newton_root(residual, jacobian, start: np.ndarray, segment: float) -> np.ndarray | None:
    """The root of the two equations of eq. 10 (two unknowns) by Newton's method from
    ``start``, or None where it does not converge quadratically within
    ``NEWTON_MAX_ITERATIONS``, moves more than half a cut length from ``start`` (the
    second intersection of the circles lies on the far side) or leaves the tissue.

    C(X) = 0 at the tip point, so this is the root LM converges to from the same start, in
    fewer evaluations of u and F than LM (its trial steps and finite stopping
    tolerances); LM, with its restarts, remains for the rest."""
    x = np.array(start, dtype=float)
    try:
        for _ in range(NEWTON_MAX_ITERATIONS):
            r = residual(x)
            if np.max(np.abs(r)) <= 1e-13:  # mm: as close as LM's xtol gets X
                return x
            jac = jacobian(x)
            det = jac[0, 0] * jac[1, 1] - jac[0, 1] * jac[1, 0]
            if not np.isfinite(det) or abs(det) < 1e-12 * np.abs(jac).max() ** 2:
                return None
            step = np.linalg.solve(jac, -r)
            if np.linalg.norm(x + step - start) > 0.5 * segment:
                return None
            if np.linalg.norm(step) <= 1e-14 * max(1.0, float(np.abs(x).max())):
                return x + step if np.max(np.abs(r)) <= 1e-10 else None  # round-off
            x = x + step
    except ValueError:  # left every particle's support
        return None
    return None
