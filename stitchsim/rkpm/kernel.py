"""Cubic B-spline window function (the RKPM kernel) and its derivative.

The one-dimensional cubic B-spline with support radius 1, in the normalised
distance z = |r| / a (a = dilation, mm):

    w(z) = 2/3 - 4 z^2 + 4 z^3                     0   <= z <= 1/2
    w(z) = 4/3 - 4 z + 4 z^2 - 4/3 z^3             1/2 <  z <= 1
    w(z) = 0                                        z > 1

It is C2 continuous, so the RK shape functions built on it are C2 as well.
The 2D kernel used by stitchsim is the *tensor product*
phi_a(X - X_I) = w(|dx| / a) w(|dy| / a): its support is the square
|dx| < a, |dy| < a, which is exactly what a Chebyshev-metric (p = inf)
neighbour query returns.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def cubic_bspline(z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The cubic B-spline and its derivative.

    Args:
        z: normalised distances |r| / a >= 0, dimensionless, any shape.

    Returns:
        (w(z), dw/dz), dimensionless, the shape of ``z``.
    """
    z = np.asarray(z, dtype=float)
    w = np.zeros_like(z)
    dw = np.zeros_like(z)
    inner = z <= 0.5
    outer = (z > 0.5) & (z < 1.0)
    zi = z[inner]
    w[inner] = 2.0 / 3.0 - 4.0 * zi**2 + 4.0 * zi**3
    dw[inner] = -8.0 * zi + 12.0 * zi**2
    zo = z[outer]
    w[outer] = 4.0 / 3.0 - 4.0 * zo + 4.0 * zo**2 - 4.0 / 3.0 * zo**3
    dw[outer] = -4.0 + 8.0 * zo - 4.0 * zo**2
    return w, dw


def tensor_kernel(
    dx: NDArray[np.float64], dy: NDArray[np.float64], a: NDArray[np.float64] | float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Tensor-product kernel phi_a(dx, dy) and its gradient w.r.t. the evaluation point.

    Args:
        dx: X - X_I along x, mm, (pairs,) float (any shape).
        dy: X - X_I along y, mm, the shape of ``dx``.
        a: dilation, mm: a scalar or one per pair.

    Returns:
        (phi, dphi/dX, dphi/dY), the shape of ``dx``: phi dimensionless, the derivatives
        in 1/mm.
    """
    wx, dwx = cubic_bspline(np.abs(dx) / a)
    wy, dwy = cubic_bspline(np.abs(dy) / a)
    phi = wx * wy
    dphi_dx = dwx * np.sign(dx) / a * wy
    dphi_dy = wx * dwy * np.sign(dy) / a
    return phi, dphi_dx, dphi_dy
