"""The tissue's displacement at fixed reference points after every step, interpolated.

An InsertionResult holds the RK coefficients after each step k = 0..N (k = 0: undeformed);
u_k(X) = sum_I N_I(X) d_I^k. For points fixed for a whole video (the mesh grid, the track,
the markers) the shape functions are evaluated once and all the steps are one sparse
product. Between steps the field is interpolated linearly in the fractional step s,
u(s) = (1 - w) u_k + w u_{k+1} with k = floor(s), w = s - k: the frames between two
equilibria show a linear blend of them (the physics is never re-run).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def displacement_history(result, points_mm: ArrayLike) -> NDArray[np.float64]:
    """u (N+1, n, 2) mm at reference points (n, 2) mm after each step 0..N of ``result``.

    Equal to ``result.displacement(points_mm, step=k)`` for every k, from one evaluation of
    the shape functions.

    Args:
        result: an ``InsertionResult`` (its displacement field).
        points_mm: (n, 2) float, reference points, tissue plane, mm.

    Returns:
        (N+1, n, 2) float, u, tissue plane, mm.
    """
    return result.displacement_field.displacement_all_steps(points_mm)


def held_history(result, points_mm: ArrayLike, radius_mm: float) -> NDArray[np.float64]:
    """u (N+1, n, 2) mm as the needle holds it at each point: its mean over a bump of
    ``radius_mm`` cut to the body (``needle.BumpMeans``, the insertion's quadrature at the
    model's smallest spacing), as ``NeedleTissue.held_displacement``.

    Args:
        result: an ``InsertionResult`` (its displacement field and scenario).
        points_mm: (n, 2) float, reference points, tissue plane, mm.
        radius_mm: the bump's radius, mm (> 0).

    Returns:
        (N+1, n, 2) float, u, tissue plane, mm.
    """
    from stitchsim.needle import BumpMeans, bump_points_per_radius

    t = result.scenario.tissue
    per_radius = bump_points_per_radius(
        radius_mm, min(t.spacing_mm, t.needle_spacing_mm, t.track_spacing_mm))
    bumps = BumpMeans.of(points_mm, radius_mm, t.width_mm, t.height_mm, per_radius)
    return bumps.mean(displacement_history(result, bumps.points), axis=1)


class FieldHistory:
    """u at fixed reference points after every step, and between steps.

    Args:
        result: an InsertionResult (its displacement field).
        points_mm: (n, 2) reference points, mm.
        hold_radius_mm: > 0: u as the needle holds it there, its mean over a bump of this
            radius (``held_history``); 0: u at the points.
    """

    def __init__(self, result, points_mm: ArrayLike, hold_radius_mm: float = 0.0) -> None:
        self.points_mm = np.atleast_2d(np.asarray(points_mm, dtype=float)).copy()
        self.history_mm = (held_history(result, self.points_mm, hold_radius_mm)
                           if hold_radius_mm > 0 else
                           displacement_history(result, self.points_mm))

    @property
    def n_steps(self) -> int:
        """N: the history holds steps 0..N."""
        return self.history_mm.shape[0] - 1

    def at(self, step: float) -> NDArray[np.float64]:
        """u (n, 2) mm at fractional step ``step`` (clipped to [0, N]).

        Args:
            step: the fractional step s.

        Returns:
            (n, 2) float, u(s) = (1 - w) u_k + w u_{k+1}, tissue plane, mm.
        """
        s = float(np.clip(step, 0.0, self.n_steps))
        k = min(int(np.floor(s)), self.n_steps - 1) if self.n_steps > 0 else 0
        w = s - k
        if w == 0.0 or self.n_steps == 0:
            return self.history_mm[k].copy()
        return (1.0 - w) * self.history_mm[k] + w * self.history_mm[k + 1]

    def max_magnitude_mm(self) -> float:
        """Largest |u| over the points and the steps, mm."""
        return float(np.linalg.norm(self.history_mm, axis=-1).max())
