"""Particle layouts of the RKPM model (mm): a grid, nested graded patches, a jittered grid.

Only numpy: the scenario checks count a layout's particles (``graded_particle_count``)
without importing the model.
"""

from __future__ import annotations

import math

import numpy as np

#: Kernel half-width a = DILATION_FACTOR * h. Chosen by measurement (bench/rkpm_newton.py):
#: see the module docstring of bench/rkpm_newton.py.
DEFAULT_DILATION_FACTOR = 1.5


def grid_particles(width: float, height: float, spacing: float) -> np.ndarray:
    """Regular particle grid over [0, W] x [0, H] with spacing as close to ``spacing`` as fits.

    Args:
        width: W, mm.
        height: H, mm.
        spacing: the wanted spacing, mm (each axis uses the nearest that divides it).

    Returns:
        (N, 2) float particles, mm, row by row from (0, 0).
    """
    nx = max(1, round(width / spacing))
    ny = max(1, round(height / spacing))
    xs = np.linspace(0.0, width, nx + 1)
    ys = np.linspace(0.0, height, ny + 1)
    X, Y = np.meshgrid(xs, ys)
    return np.column_stack([X.ravel(), Y.ravel()])


def _graded_grid(width: float, height: float, spacing: float,
                 zones: list[tuple[float, float, float, float]]
                 ) -> tuple[float, float, list[tuple[float, float, float, float]]]:
    """(hx, hy, snapped zones) of ``graded_particles``: the body's grid spacings and each
    zone snapped outward to the grid lines of the level around it (mm)."""
    nx = max(1, round(width / spacing))
    ny = max(1, round(height / spacing))
    hx, hy = width / nx, height / ny
    rects = []
    for k, (x0, x1, y0, y1) in enumerate(zones):
        gx, gy = hx / 2**k, hy / 2**k  # grid of the level around zone k
        snapped = (max(0.0, np.floor(x0 / gx + 1e-9) * gx),
                   min(width, np.ceil(x1 / gx - 1e-9) * gx),
                   max(0.0, np.floor(y0 / gy + 1e-9) * gy),
                   min(height, np.ceil(y1 / gy - 1e-9) * gy))
        if snapped[1] <= snapped[0] or snapped[3] <= snapped[2]:
            raise ValueError(f"refinement zone {k} is empty")
        rects.append(snapped)
    return hx, hy, rects


def graded_particles(
    width: float, height: float, spacing: float, zones: list[tuple[float, float, float, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """Nested grid patches: the body at ``spacing`` and ``zones[k]`` = (x0, x1, y0, y1) at
    spacing / 2^(k+1).

    Each zone is snapped outward to the grid lines of the level around it, so a patch's
    boundary particles are shared by both levels and the spacing jumps by 2 across it;
    the coarser particles inside a finer patch (boundary included) are dropped.
    ``graded_particle_count`` gives N without building them.

    Args:
        width: W, mm.
        height: H, mm.
        spacing: the body's spacing, mm.
        zones: (x0, x1, y0, y1) rectangles, mm; zone k is filled at spacing / 2^(k+1).

    Returns:
        (particles, local spacing): (N, 2) float, mm, and (N,) float, mm (the larger of a
        level's two grid spacings).

    Raises:
        ValueError: a zone is empty once snapped.
    """
    hx, hy, rects = _graded_grid(width, height, spacing, zones)
    tol = 1e-9 * max(width, height)
    points, local = [], []
    for level in range(len(rects) + 1):
        gx, gy = hx / 2**level, hy / 2**level
        x0, x1, y0, y1 = (0.0, width, 0.0, height) if level == 0 else rects[level - 1]
        xs = x0 + gx * np.arange(round((x1 - x0) / gx) + 1)
        ys = y0 + gy * np.arange(round((y1 - y0) / gy) + 1)
        X, Y = np.meshgrid(xs, ys)
        pts = np.column_stack([X.ravel(), Y.ravel()])
        if level < len(rects):
            a0, a1, b0, b1 = rects[level]
            inside = ((pts[:, 0] >= a0 - tol) & (pts[:, 0] <= a1 + tol) & (pts[:, 1] >= b0 - tol)
                      & (pts[:, 1] <= b1 + tol))
            pts = pts[~inside]
        points.append(pts)
        local.append(np.full(len(pts), max(gx, gy)))
    return np.vstack(points), np.concatenate(local)


def graded_particle_count(width: float, height: float, spacing: float,
                          zones: list[tuple[float, float, float, float]]) -> float:
    """The number of particles ``graded_particles`` would make, by arithmetic only (cheap
    for any size: input checks use it before anything is allocated). Exact while the
    count fits a float's integers; ``inf`` where it overflows.

    Args:
        width: W, mm.
        height: H, mm.
        spacing: the body's spacing, mm.
        zones: (x0, x1, y0, y1) rectangles, mm, as ``graded_particles``.

    Returns:
        N as a float; ``inf`` also where ``graded_particles`` would raise.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        if not (math.isfinite(width / spacing) and math.isfinite(height / spacing)):
            return math.inf
        try:
            hx, hy, rects = _graded_grid(width, height, spacing, zones)
        except (ValueError, OverflowError, ZeroDivisionError):
            return math.inf

        def lattice(x0: float, x1: float, y0: float, y1: float, gx: float, gy: float) -> float:
            cells_x, cells_y = (x1 - x0) / gx, (y1 - y0) / gy
            if not (math.isfinite(cells_x) and math.isfinite(cells_y)):
                return math.inf
            return float(round(cells_x) + 1) * float(round(cells_y) + 1)

        total = 0.0
        for level in range(len(rects) + 1):
            gx, gy = hx / 2**level, hy / 2**level
            if not (gx > 0 and gy > 0):
                return math.inf
            box = (0.0, width, 0.0, height) if level == 0 else rects[level - 1]
            total += lattice(*box, gx, gy)
            if level < len(rects):
                total -= lattice(*rects[level], gx, gy)
            if not math.isfinite(total):
                return math.inf
        return total


def jittered_particles(width: float, height: float, spacing: float, amplitude: float = 0.3,
                       seed: int = 0) -> np.ndarray:
    """Grid particles moved randomly by up to ``amplitude * spacing`` (edge particles slide
    along their edge only, corners stay), for tests on non-uniform layouts.

    Args:
        width: W, mm.
        height: H, mm.
        spacing: the grid's spacing, mm (``grid_particles``).
        amplitude: the largest shift per axis as a fraction of ``spacing``, dimensionless.
        seed: the NumPy random generator's seed.

    Returns:
        (N, 2) float particles, mm.
    """
    pts = grid_particles(width, height, spacing)
    rng = np.random.default_rng(seed)
    tol = 1e-9 * max(width, height)
    shift = rng.uniform(-amplitude * spacing, amplitude * spacing, pts.shape)
    on_x = (np.abs(pts[:, 0]) < tol) | (np.abs(pts[:, 0] - width) < tol)
    on_y = (np.abs(pts[:, 1]) < tol) | (np.abs(pts[:, 1] - height) < tol)
    shift[on_x, 0] = 0.0
    shift[on_y, 1] = 0.0
    return pts + shift
