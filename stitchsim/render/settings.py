"""What a render looks like (size, camera, timing, magnification) and the checks of it.

Every check raises ``InputError`` naming the function and its parameter (``RenderSettings:
fps: must be in [1, 240], got 0``); the CLI words it as the option (``--fps``) and can refuse
bad arguments before any long work (exit code 2).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from stitchsim.config import check_dataclass, check_number, setting
from stitchsim.errors import InputError

CAMERAS = ("closeup", "overview")
"""Cameras of the scene (models/scene.xml) that a render can look through."""

MIN_SIZE_PX = 64
MAX_SIZE_PX = 4096
MAX_FPS = 240
MAX_FRAMES_PER_STEP = 100
MAX_MAGNIFY = 100.0

_SIZE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' (pixels) -> (W, H); InputError unless both are even and in [64, 4096].

    Args:
        text: e.g. "640x480" (x or X, spaces allowed).

    Returns:
        (width, height), pixels.

    Raises:
        InputError: not WIDTHxHEIGHT, or a size odd or out of range.
    """
    match = _SIZE.match(text or "")
    if not match:
        raise InputError("parse_size", "text", "expected WIDTHxHEIGHT in pixels (e.g. "
                         f"640x480), got {text!r}")
    width, height = int(match.group(1)), int(match.group(2))
    check_size(width, height)
    return width, height


def check_size(width: int, height: int) -> None:
    """InputError unless width and height are even pixel counts in [64, 4096] (H.264 4:2:0
    chroma needs even sizes).

    Args:
        width: pixels.
        height: pixels.

    Raises:
        InputError: a size not an integer, out of range or odd.
    """
    for name, value in (("width", width), ("height", height)):
        check_number(value, "check_size", name, integer=True, ge=MIN_SIZE_PX, le=MAX_SIZE_PX)
        if value % 2:
            raise InputError("check_size", name, f"must be even (H.264), got {value}")


@dataclass(frozen=True)
class RenderSettings:
    """Image size (px), camera, video timing and deformation magnification.

    Attributes:
        width: width of the whole frame in pixels (side by side: both panels).
        height: height of the whole frame in pixels.
        camera: one of CAMERAS.
        fps: video frames per second.
        frames_per_step: video frames per insertion step (see ``timeline``).
        magnify: the tissue is drawn at X + magnify * u(X); 1 is true scale.
        shadows: shadows and floor reflections (off by default: they are costly with a
            software renderer such as llvmpipe).
        antialias: 4x multisampling (also costly with llvmpipe).
        inset: with the overview camera, the close-up in a picture-in-picture inset.

    Raises:
        InputError: a value out of range (naming ``RenderSettings`` and the field).
    """

    width: int = 640
    height: int = 480
    camera: str = setting("closeup", choices=CAMERAS)
    fps: int = setting(25, ge=1, le=MAX_FPS)
    frames_per_step: int = setting(5, ge=1, le=MAX_FRAMES_PER_STEP)
    magnify: float = setting(1.0, ge=1.0, le=MAX_MAGNIFY)
    shadows: bool = False
    antialias: bool = True
    inset: bool = True

    def __post_init__(self) -> None:
        check_size(self.width, self.height)
        check_dataclass(self, "RenderSettings")
