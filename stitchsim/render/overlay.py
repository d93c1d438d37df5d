"""2D drawing around a rendered panel: title bar, info strip (text, marker key, colour scale).

All of it is MuJoCo's own 2D drawing (``mjr_rectangle``, ``mjr_label``), called after
``mjr_render`` for the panel (pixels, origin bottom-left). The title bar and the info strip
lie outside the 3D view (``PanelLayout``), so they never cover the tissue.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from stitchsim.render.colormap import colours

LEGEND_STEPS = 48
"""Rectangles in the colour bar."""

TEXT_RGB = (1.0, 1.0, 1.0)
KEY_RGB = (0.75, 0.78, 0.82)
TITLE_BACKGROUND_RGBA = (0.16, 0.18, 0.21, 1.0)
STRIP_BACKGROUND_RGBA = (0.1, 0.11, 0.13, 1.0)

STRIP_ROWS = 3
"""Rows of text in the info strip: state, exit error (and grasp), marker key."""

ROW_GAP_PX = 2
STRIP_PAD_PX = 4
TITLE_PAD_PX = 8
TEXT_LEFT_PX = 8
COLOUR_BAR_FRACTION = 0.22
"""Colour bar length as a fraction of the panel width (at least 60 px)."""


@dataclass(frozen=True)
class PanelLayout:
    """Where a panel's parts go (pixels, origin bottom-left, as ``mjr_render`` takes them).

    Attributes:
        scene: the 3D view.
        title: the title bar above it, or None for an untitled panel.
        strip: the info strip below it.
    """

    scene: mujoco.MjrRect
    title: mujoco.MjrRect | None
    strip: mujoco.MjrRect


def row_height(char_height: int) -> int:
    """Height of one text row of the strip (and of the title bar's text), pixels.

    Args:
        char_height: the font's character height (``MjrContext.charHeight``), pixels.

    Returns:
        Pixels.
    """
    return int(char_height) + ROW_GAP_PX


def panel_layout(viewport: mujoco.MjrRect, char_height: int, titled: bool) -> PanelLayout:
    """Split a panel into title bar (if ``titled``), 3D view and info strip; the title uses
    the normal font, so every panel's title has one size.

    Args:
        viewport: the panel (pixels, origin bottom-left).
        char_height: the normal font's character height, pixels.
        titled: give the panel a title bar.

    Returns:
        The ``PanelLayout`` (the 3D view at least 1 px high).
    """
    strip_h = STRIP_ROWS * row_height(char_height) + 2 * STRIP_PAD_PX
    title_h = int(char_height) + TITLE_PAD_PX if titled else 0
    top = viewport.bottom + viewport.height
    strip = mujoco.MjrRect(viewport.left, viewport.bottom, viewport.width, strip_h)
    title = (mujoco.MjrRect(viewport.left, top - title_h, viewport.width, title_h)
             if titled else None)
    scene = mujoco.MjrRect(viewport.left, viewport.bottom + strip_h, viewport.width,
                           max(1, viewport.height - strip_h - title_h))
    return PanelLayout(scene, title, strip)


def text_width(con: mujoco.MjrContext, text: str, big: bool = False) -> int:
    """Width in pixels of one line of text in the normal (or big) font.

    Args:
        con: the MuJoCo render context (its character widths).
        text: one line (characters past 126 count as 126's width).
        big: the big font instead of the normal one.

    Returns:
        Pixels.
    """
    widths = con.charWidthBig if big else con.charWidth
    return int(sum(widths[min(ord(c), 126)] for c in text))


def _text(con: mujoco.MjrContext, left: int, bottom: int, height: int, text: str,
          rgb: tuple[float, float, float] = TEXT_RGB,
          background: tuple[float, float, float, float] = STRIP_BACKGROUND_RGBA) -> int:
    """Left-aligned text in a box of ``height`` px at (left, bottom); returns its width."""
    width = text_width(con, text) + 4
    mujoco.mjr_label(mujoco.MjrRect(left, bottom, width, height), mujoco.mjtFont.mjFONT_NORMAL,
                     text, *background, *rgb, con)
    return width


def draw_title(con: mujoco.MjrContext, rect: mujoco.MjrRect, text: str) -> None:
    """The title bar (normal font, centred).

    Args:
        con: the MuJoCo render context.
        rect: the title bar (``PanelLayout.title``), pixels.
        text: the title.
    """
    mujoco.mjr_label(rect, mujoco.mjtFont.mjFONT_NORMAL, text, *TITLE_BACKGROUND_RGBA,
                     *TEXT_RGB, con)


def draw_separator(viewport: mujoco.MjrRect, width_px: int = 2) -> None:
    """A vertical line on the panel's left edge (between side-by-side panels).

    Args:
        viewport: the panel, pixels.
        width_px: the line's width, pixels.
    """
    mujoco.mjr_rectangle(mujoco.MjrRect(viewport.left, viewport.bottom, width_px,
                                        viewport.height), 0.9, 0.9, 0.9, 1.0)


def colour_bar_width(viewport_width: int) -> int:
    """Length in pixels of the strip's colour bar for a panel this wide.

    Args:
        viewport_width: the panel's width, pixels.

    Returns:
        COLOUR_BAR_FRACTION of it, at least 60, pixels.
    """
    return max(60, int(COLOUR_BAR_FRACTION * viewport_width))


def fill(rect: mujoco.MjrRect, rgba: tuple[float, float, float, float]) -> None:
    """An opaque rectangle (e.g. the strip's background).

    Args:
        rect: the rectangle, pixels.
        rgba: its colour, RGBA in [0, 1].
    """
    mujoco.mjr_rectangle(rect, *rgba)


def draw_strip(con: mujoco.MjrContext, rect: mujoco.MjrRect, lines: list[str], key: str,
               max_mm: float, title: str = "|u| mm") -> None:
    """The info strip: up to two text rows and the marker key on the left, a horizontal
    colour bar (title above, ticks 0, max/2, max below) on the right.

    Args:
        con: the MuJoCo render context.
        rect: the strip (``PanelLayout.strip``).
        lines: the state rows, top first (at most STRIP_ROWS - 1).
        key: the marker key (bottom row).
        max_mm: |u| at the top of the colour scale (mm).
        title: the colour bar's label.
    """
    fill(rect, STRIP_BACKGROUND_RGBA)
    row = row_height(con.charHeight)
    rows = [rect.bottom + STRIP_PAD_PX + (STRIP_ROWS - 1 - k) * row for k in range(STRIP_ROWS)]
    left = rect.left + TEXT_LEFT_PX
    for line, bottom in zip(lines[:STRIP_ROWS - 1], rows, strict=False):
        _text(con, left, bottom, row, line)
    _text(con, left, rows[-1], row, key, rgb=KEY_RGB)
    bar_w = colour_bar_width(rect.width)
    digit = int(con.charWidth[ord("0")])
    right = rect.left + rect.width - TEXT_LEFT_PX - 2 * digit
    bar_left = right - bar_w
    bar_bottom = rows[1] + 3
    bar_h = max(4, row - 6)
    mujoco.mjr_rectangle(mujoco.MjrRect(bar_left - 1, bar_bottom - 1, bar_w + 2, bar_h + 2),
                         0.0, 0.0, 0.0, 1.0)
    edges = np.round(np.linspace(0, bar_w, LEGEND_STEPS + 1)).astype(int)
    rgb = colours((np.arange(LEGEND_STEPS) + 0.5) / LEGEND_STEPS)
    for k in range(LEGEND_STEPS):
        mujoco.mjr_rectangle(mujoco.MjrRect(bar_left + int(edges[k]), bar_bottom,
                                            int(edges[k + 1] - edges[k]), bar_h),
                             float(rgb[k, 0]), float(rgb[k, 1]), float(rgb[k, 2]), 1.0)
    _text(con, bar_left + (bar_w - text_width(con, title) - 4) // 2, rows[0], row, title,
          rgb=KEY_RGB)
    for fraction in (0.0, 0.5, 1.0):
        label = f"{fraction * max_mm:.3g}"
        width = text_width(con, label) + 4
        _text(con, bar_left + int(round(fraction * bar_w)) - width // 2, rows[2], row, label,
              rgb=KEY_RGB)


def strip_text_width(con: mujoco.MjrContext, viewport_width: int) -> int:
    """Room in pixels for the strip's text rows left of the colour bar.

    Args:
        con: the MuJoCo render context (its character widths).
        viewport_width: the panel's width, pixels.

    Returns:
        Pixels.
    """
    digit = int(con.charWidth[ord("0")])
    return (viewport_width - 2 * TEXT_LEFT_PX - 2 * digit - colour_bar_width(viewport_width)
            - 3 * digit)
