"""Shared inputs of the render tests: one simulated stitch per test session (cached).

The unplanned 3 x 10 cm stitch (scenarios/block_3x10.toml) at its own resolution takes about
4 s here; a coarser particle spacing is not accepted by the scenario checks (needle_spacing
must stay <= 1.5 x the track segment) or leaves points with too few particle supports.
"""

from __future__ import annotations

import functools
from pathlib import Path

import stitchsim.render  # noqa: F401  (MUJOCO_GL before mujoco)
from stitchsim.planning.runner import run_plan
from stitchsim.results import save_result
from stitchsim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_3X10 = ROOT / "scenarios" / "block_3x10.toml"


@functools.lru_cache(maxsize=2)
def unplanned(name: str):
    """The unplanned stitch of scenarios/block_NAME.toml (simulated once per session)."""
    return run_plan(load_scenario(ROOT / "scenarios" / f"block_{name}.toml"), "none")


def unplanned_3x10():
    """The unplanned stitch of block_3x10 (simulated once per session)."""
    return unplanned("3x10")


@functools.lru_cache(maxsize=1)
def stored_3x10(folder: str) -> Path:
    """unplanned_3x10() saved as an .npz in ``folder`` (once per session and folder)."""
    path = Path(folder) / "block_3x10_none.npz"
    save_result(unplanned_3x10(), path)
    return path
