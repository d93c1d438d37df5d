"""Displacement magnitude -> colour: a perceptually uniform sequential map (viridis).

The map is used twice: as the tissue mesh's texture (every vertex gets the texture
coordinate of its normalised displacement magnitude, so the colour is interpolated across
the triangles by OpenGL) and for the legend drawn on the frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: viridis sampled at 0, 1/8, ..., 1 (matplotlib's table), RGB in [0, 1].
_ANCHORS = np.array([
    [0.267004, 0.004874, 0.329415],
    [0.278826, 0.175490, 0.483397],
    [0.229739, 0.322361, 0.545706],
    [0.172719, 0.448791, 0.557885],
    [0.127568, 0.566949, 0.550556],
    [0.157851, 0.683765, 0.501686],
    [0.369214, 0.788888, 0.382914],
    [0.678489, 0.863742, 0.189503],
    [0.993248, 0.906157, 0.143936],
])
_ANCHOR_POSITIONS = np.linspace(0.0, 1.0, len(_ANCHORS))

TEXTURE_WIDTH = 256
"""Texels of the colour-scale texture."""


def colours(values: ArrayLike) -> NDArray[np.float64]:
    """Colours (n, 3) in [0, 1] of normalised values (n,) (clipped to [0, 1]).

    Args:
        values: (n,) float, normalised magnitudes (0: the map's start, 1: its end).

    Returns:
        (n, 3) float, RGB in [0, 1].
    """
    v = np.clip(np.asarray(values, dtype=float), 0.0, 1.0)
    return np.column_stack([np.interp(v, _ANCHOR_POSITIONS, _ANCHORS[:, c]) for c in range(3)])


TEXTURE_ROWS = 64
"""Texture rows: the map in the lower half, the darkened map (grid lines) in the upper half.
Many rows keep the halves apart in the texture's mipmaps (tiny tissue in the overview)."""
LINE_SHADE = 0.25
"""Grid lines are drawn in the map's colour times this factor."""


def texture_rgb(width: int = TEXTURE_WIDTH) -> bytes:
    """The colour-scale texture, width x TEXTURE_ROWS RGB uint8 bytes (row-major): texel
    (row, i) holds the map at value i / (width - 1), darkened by LINE_SHADE in the upper
    half of the rows (texture v > 1/2).

    Args:
        width: texels per row.

    Returns:
        width * TEXTURE_ROWS * 3 bytes.
    """
    rgb = colours(np.linspace(0.0, 1.0, width))
    rows = np.repeat(rgb[None], TEXTURE_ROWS, axis=0)
    rows[TEXTURE_ROWS // 2:] *= LINE_SHADE
    return (np.round(rows * 255.0)).astype(np.uint8).tobytes()


def texture_coordinate(values: ArrayLike, width: int = TEXTURE_WIDTH) -> NDArray[np.float64]:
    """Texture u coordinate (n,) of normalised values: the centre of their texel.

    Texel centres lie at (i + 0.5) / width; value 0 maps to the first centre and 1 to the
    last, so linear texture filtering never reaches past the map's ends.

    Args:
        values: (n,) float, normalised magnitudes (clipped to [0, 1]).
        width: the texture's width in texels.

    Returns:
        (n,) float, texture u in (0, 1).
    """
    v = np.clip(np.asarray(values, dtype=float), 0.0, 1.0)
    return (0.5 + v * (width - 1)) / width


SURFACE_V = 0.25
"""Texture v of the tissue's surface (middle of the lower half)."""
LINE_V = 0.75
"""Texture v of the grid lines (middle of the upper half)."""


NICE_MANTISSAS = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


def nice_upper_bound(value: float) -> float:
    """Smallest m x 10^k >= value (> 0) with m one of NICE_MANTISSAS; 1 for value <= 0.

    Args:
        value: the largest value the scale must show (any unit; 1 also for NaN or inf).

    Returns:
        The bound, in the unit of ``value``.
    """
    if not value > 0.0 or not math.isfinite(value):
        return 1.0
    exponent = math.floor(math.log10(value))
    for mantissa in NICE_MANTISSAS:
        bound = mantissa * 10.0**exponent
        if bound >= value * (1.0 - 1e-12):
            return bound
    return 10.0 ** (exponent + 1)  # pragma: no cover - the loop always returns
