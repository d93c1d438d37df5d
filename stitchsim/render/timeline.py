"""Which insertion step every video frame shows.

Frame count rule: a video of a result with N insertion steps at F frames per step has
exactly N * F frames. Frame j (0-based) shows the fractional step s_j = (j + 1) / F, so
step k is shown by the F frames j = (k-1) F ... k F - 1, which move from step k-1 to
step k and end on step k exactly; the last frame is the final state (step N). Between
two steps everything (the tissue's displacement field, the needle centre and angle, the
arm's joints) is interpolated linearly in s. Step 0 (undeformed, the tip at the entry
point) is the state before the first frame; a PNG of it can be rendered with --step 0.

Side by side, the video has max(N_a, N_b) * F frames and the panel with fewer steps
holds its final state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Timeline:
    """Frames of a video: ``n_steps`` insertion steps at ``frames_per_step`` frames each.

    Attributes:
        n_steps: N, at least 1.
        frames_per_step: F, at least 1.

    Raises:
        ValueError: N or F below 1.
    """

    n_steps: int
    frames_per_step: int

    def __post_init__(self) -> None:
        if self.n_steps < 1 or self.frames_per_step < 1:
            raise ValueError(f"need n_steps >= 1 and frames_per_step >= 1, got "
                             f"{self.n_steps}, {self.frames_per_step}")

    @property
    def n_frames(self) -> int:
        """N * F."""
        return self.n_steps * self.frames_per_step

    def steps(self) -> NDArray[np.float64]:
        """Fractional step (n_frames,) of every frame: s_j = (j + 1) / F."""
        return (np.arange(self.n_frames) + 1.0) / self.frames_per_step
