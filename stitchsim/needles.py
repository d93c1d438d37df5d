"""Named suture needles (presets a scenario or sweep can name with ``needle.preset``).

Each preset is a rigid circular needle: radius R (mm), arc (rad: pi for a 1/2 circle) and
wire diameter (mm). The simulation uses R (the bite is 2R wide and the needle turns by
pi about its centre); the robot scene builds the MuJoCo needle from all three, and the
stitch timing uses R (arc length per step R * step_rad).

Sources: Ethicon's wound closure manual gives each needle's body length along the arc
(SH 26 mm, CT-1 36 mm, both 1/2 circle), so R = length / pi for a half circle; the SH
radius is the paper's measured 8.88 mm (Heydari Khabbaz & Patriciu 2011, their needle),
slightly above the nominal 26 / pi = 8.28 mm. Wire diameters are the nominal sizes of
those bodies (taper point, 2-0 / 0 sutures), approximate to +-0.05 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class NeedlePreset:
    """A named rigid circular needle."""

    name: str
    radius_mm: float
    arc_rad: float
    wire_diameter_mm: float
    source: str


NEEDLE_PRESETS: dict[str, NeedlePreset] = {
    "SH": NeedlePreset("SH", 8.88, math.pi, 0.66,
                       "Ethicon SH, 26 mm 1/2 circle; R as measured in the paper"),
    "CT-1": NeedlePreset("CT-1", 36.0 / math.pi, math.pi, 0.97,
                         "Ethicon CT-1, 36 mm 1/2 circle; R = 36 mm / pi"),
}

#: The paper's needle.
DEFAULT_NEEDLE = "SH"
