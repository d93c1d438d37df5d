"""Where the needle would leave the tissue now: the exit point estimate of a frame.

The needle circle (centre O, radius R) leaves the deformed top surface where
|X + u(X) - O| = R for a top-edge point X = (s, H), scanning from the entry (R from the bite
centre on the entry side) toward the exit side: a shallow track (a sagging strip) leaves
the surface between the entry and the bite centre. Here u is
the frame's (interpolated) field sampled at fixed top-edge points, as the needle holds the
material there (``render.field.held_history``), and the crossing is the root of the
quadratic through the three samples around it, so after the last step the estimate is the
result's exit point to within the sampling error.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

EXIT_SAMPLES = 561
"""Top-edge samples from the entry side's R to 2.5 R beyond the bite centre on the exit side."""


def exit_side_samples(centre_x_mm: float, radius_mm: float, turn_sign: int, width_mm: float,
                      height_mm: float, count: int = EXIT_SAMPLES) -> NDArray[np.float64]:
    """Reference top-edge points (count, 2) mm from the entry (R from the bite centre on the
    entry side) toward the exit side, to 2.5 R beyond the centre.

    Both ends are clipped to the block's width [0, W].

    Args:
        centre_x_mm: the bite centre's x_t, tissue plane, mm.
        radius_mm: the needle radius R, mm.
        turn_sign: -1 clockwise (exit at smaller x), +1 counter-clockwise.
        width_mm: the block's width W, mm.
        height_mm: the block's height H (the top edge y_t = H), mm.
        count: the number of samples.

    Returns:
        (count, 2) float, reference points, tissue plane, mm.
    """
    start = float(np.clip(centre_x_mm - turn_sign * radius_mm, 0.0, width_mm))
    end = float(np.clip(centre_x_mm + turn_sign * 2.5 * radius_mm, 0.0, width_mm))
    s = np.linspace(start, end, count)
    return np.column_stack([s, np.full(count, height_mm)])


def exit_crossing_mm(samples_mm: NDArray[np.float64], displacement_mm: NDArray[np.float64],
                     centre_mm: NDArray[np.float64], radius_mm: float) -> float | None:
    """Reference abscissa s* (mm) where the needle circle crosses the deformed top surface,
    from samples ordered from the entry toward the exit side (the root of the quadratic
    through the three samples around the first crossing, the chord's where it has none
    between them); None if it does not cross there.

    Args:
        samples_mm: (n, 2) float, reference top-edge points (``exit_side_samples``), mm.
        displacement_mm: (n, 2) float, u at those points, mm.
        centre_mm: (2,) float, the needle centre O, tissue plane, mm.
        radius_mm: the needle radius R, mm.

    Returns:
        The reference x_t of the first crossing from inside to outside the circle, mm, or
        None.
    """
    rel = samples_mm + displacement_mm - np.asarray(centre_mm, dtype=float)
    gap = np.linalg.norm(rel, axis=1) - radius_mm
    crossings = np.flatnonzero((gap[:-1] < 0.0) & (gap[1:] >= 0.0))
    if len(crossings) == 0:
        return None
    k = int(crossings[0])
    x = samples_mm[:, 0]
    w = gap[k] / (gap[k] - gap[k + 1])
    linear = float(x[k] + w * (x[k + 1] - x[k]))
    # the gap through three samples around the crossing: a grazing exit crosses at a small
    # slope, where the chord's error is largest
    near = slice(k - 1, k + 2) if k > 0 else slice(k, k + 3)
    if len(x[near]) < 3:
        return linear
    origin = x[k]
    roots = np.roots(np.polyfit(x[near] - origin, gap[near], 2)) + origin
    lo, hi = sorted((x[k], x[k + 1]))
    inside = [float(r.real) for r in roots if abs(r.imag) < 1e-12 and lo <= r.real <= hi]
    return min(inside, key=lambda r: abs(r - linear)) if inside else linear
