"""The starting guess of a cut step's equilibrium: the last increment, moved with the tip.

A cut step moves the cutting load (spread over ``needle.cutting_radius_mm`` around the
tip) one cut length on, to new material, and adds a track point there. The part of the
displacement increment that this causes is local and travels with the tip. Far from the
tip, the increment is smooth and changes little from one step to the next. So the guess
for step n + 1, from the coefficients d_n and d_{n-1} of the last two steps, is

    d^0_I = d_n,I + (1 - w_I) Dd_I + w_I Dd(X_I - s),     Dd = d_n - d_{n-1},

Here s = q_{n+1} - q_n is the tip's move in the reference configuration. The term
Dd(X) = sum_J N_J(X) Dd_J is the RK interpolant of the increment's coefficients; it is
evaluated at X_I - s, cut to the body. The weight w_I = phi(|X_I - q_{n+1}| / r) / phi(0)
is the cubic B-spline window of radius r = ``TRANSPORT_RADIUS_MM``. Where w = 0, the
guess is linear extrapolation, 2 d_n - d_{n-1}.

The guess only changes where Newton starts: the converged state is the same to the
Newton tolerance. (Its effect on the Newton iterations: docs/performance.md.)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stitchsim.rkpm.discretization import Discretization
from stitchsim.rkpm.kernel import cubic_bspline

#: Radius (mm) around the new tip within which the last increment moves with the tip.
TRANSPORT_RADIUS_MM = 5.0


def step_guess(disc: Discretization, history: Sequence[np.ndarray],
               tip_previous: np.ndarray | None, tip_new: np.ndarray,
               radius_mm: float = TRANSPORT_RADIUS_MM) -> np.ndarray:
    """The starting free coefficients of the next step (module docstring).

    Args:
        disc: the discretisation.
        history: the free coefficients (n_free, 2) float, mm, of the steps so far (the last
            two are used; with one, it is returned).
        tip_previous: (2,) float, the last step's tip q_n (reference, mm); None where the
            last increment did not move a tip (then linear extrapolation).
        tip_new: (2,) float, q_{n+1} (reference, mm).
        radius_mm: r of the transport window, mm (<= 0: linear extrapolation).

    Returns:
        (n_free, 2) float, mm.
    """
    if len(history) < 2:
        return np.array(history[-1], dtype=float)
    d_n, d_prev = history[-1], history[-2]
    increment = d_n - d_prev
    guess = 2.0 * d_n - d_prev  # as written before: bitwise the same where w = 0
    if tip_previous is None or radius_mm <= 0:
        return guess
    tip_new = np.asarray(tip_new, dtype=float)
    shift = tip_new - np.asarray(tip_previous, dtype=float)
    X = disc.particles[disc.free]
    distance = np.linalg.norm(X - tip_new, axis=1)
    near = np.flatnonzero(distance < radius_mm)
    if len(near) == 0 or not np.any(shift):
        return guess
    weight = cubic_bspline(distance[near] / radius_mm)[0] / cubic_bspline(np.zeros(1))[0]
    moved_from = np.clip(X[near] - shift, 0.0, [disc.width, disc.height])
    increment_full = disc.expand(increment, load_factor=0.0)  # T Dd: no prescribed part
    moved, _ = disc.shape.interpolate(moved_from, increment_full)
    guess[near] += weight[:, None] * (moved - increment[near])
    return guess
