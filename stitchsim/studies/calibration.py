"""The one calibration of the model: the out-of-plane thickness on the 10x10 object.

The paper's friction (N/mm) and cutting force (N) are per object; the 2D model needs
forces per mm of thickness. The paper does not give the thickness, so it is chosen once
so that the unplanned exit error of the 10 x 10 cm object equals Table 1's 1.89 mm; the
other objects are then predictions (DESIGN.md).

The unplanned exit error falls monotonically with thickness (roughly as a power law), so
the root is found by a secant iteration on log(error) against log(thickness), bracketed
and safeguarded (bisection when the secant leaves the bracket).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from stitchsim.config import check_number
from stitchsim.errors import ConvergenceError, InputError
from stitchsim.insertion import simulate
from stitchsim.results import atomic_write_bytes
from stitchsim.scenario import Scenario

PAPER_UNPLANNED_10X10_MM = 1.89


@dataclass
class Calibration:
    """What ``calibrate_thickness`` found.

    Attributes:
        thickness_mm: the calibrated out-of-plane thickness, mm.
        exit_error_mm: the unplanned exit error at that thickness, mm.
        target_mm: the exit error aimed at, mm.
        evaluations: every simulation's (thickness mm, exit error mm), in order; inf where
            the insertion did not converge.
    """

    thickness_mm: float
    exit_error_mm: float
    target_mm: float
    evaluations: list[tuple[float, float]] = field(default_factory=list)  # (t, error)


def calibrate_thickness(scenario: Scenario, target_mm: float = PAPER_UNPLANNED_10X10_MM,
                        rtol: float = 2e-3, max_evaluations: int = 12,
                        log: Callable[[str], None] | None = None,
                        progress: Callable[[str], Callable[[int, int, str], None] | None]
                        | None = None) -> Calibration:
    """The thickness at which the unplanned exit error of ``scenario`` equals ``target_mm``
    (secant on log error against log thickness).

    Args:
        scenario: the object calibrated on (the paper: 10x10).
        target_mm: the unplanned exit error to match (mm; the paper's 1.89).
        rtol: relative tolerance on the error (dimensionless: |error - target| <=
            rtol * target).
        max_evaluations: most simulations.
        log: called with one line per simulation.
        progress: ``progress(label)`` may return a progress callback for each simulation.

    Returns:
        The ``Calibration``: the thickness (mm), the error reached and the target (mm), and
        each evaluation (thickness, error). A simulation that does not converge counts as
        an infinite error (too soft), not an exception.

    Raises:
        InputError: ``target_mm`` is not > 0.
        ConvergenceError: the tolerance was not reached in ``max_evaluations`` simulations.
    """
    check_number(target_mm, "calibrate_thickness", "target_mm", gt=0)
    evaluations: list[tuple[float, float]] = []

    def error_at(thickness: float) -> float:
        try:
            trial = scenario.with_values(**{"tissue.thickness_mm": thickness})
            step = progress(f"{scenario.name} thickness {thickness:.4f} mm") if progress else None
            err = simulate(trial, progress=step).exit_error_mm
        except ConvergenceError:
            err = math.inf  # too soft to finish: the root lies at a larger thickness
        evaluations.append((thickness, err))
        if log:
            log(f"thickness {thickness:.4f} mm -> unplanned exit error {err:.4f} mm")
        return err

    def done(err: float) -> bool:
        return math.isfinite(err) and abs(err - target_mm) <= rtol * target_mm

    # bracket [lo, hi]: lo too soft (error above target), hi too stiff; the error falls
    # with thickness. Expand by a factor until both ends exist, then secant on log-log.
    lo: tuple[float, float] | None = None
    hi: tuple[float, float] | None = None
    t = scenario.tissue.thickness_mm
    factor = 1.6
    while len(evaluations) < max_evaluations:
        e = error_at(t)
        if done(e):
            return Calibration(t, e, target_mm, evaluations)
        if e > target_mm:
            lo = (t, e)
        else:
            hi = (t, e)
        if lo is None:
            t = hi[0] / factor
        elif hi is None:
            t = lo[0] * factor
        else:
            (t_lo, e_lo), (t_hi, e_hi) = lo, hi
            x_lo, x_hi = math.log(t_lo), math.log(t_hi)
            x = 0.5 * (x_lo + x_hi)
            if math.isfinite(e_lo):  # secant: log e linear in log t
                y_lo, y_hi = math.log(e_lo), math.log(e_hi)
                secant = x_lo + (math.log(target_mm) - y_lo) * (x_hi - x_lo) / (y_hi - y_lo)
                if min(x_lo, x_hi) < secant < max(x_lo, x_hi):
                    x = secant
            t = math.exp(x)
    raise ConvergenceError(f"thickness calibration did not reach {rtol:.1%} in "
                           f"{max_evaluations} runs: {evaluations}")


_THICKNESS_LINE = re.compile(r"^(\s*thickness_mm\s*=\s*)([^#\n]*?)(\s*(#.*)?)$", re.MULTILINE)


def write_thickness(path: str | Path, thickness_mm: float, note: str) -> None:
    """Set ``tissue.thickness_mm`` in a scenario file, keeping the rest of the text.

    The file is rewritten atomically; the value gets 4 decimals and ``note`` as its
    trailing comment.

    Args:
        path: the scenario TOML file.
        thickness_mm: the thickness to write, mm.
        note: the comment written after the value.

    Raises:
        InputError: the file has neither a ``thickness_mm`` line nor a ``[tissue]`` table.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    value = f"{thickness_mm:.4f}"
    comment = f"  # {note}"
    if _THICKNESS_LINE.search(text):
        text = _THICKNESS_LINE.sub(lambda m: f"{m.group(1)}{value}{comment}", text, count=1)
    elif re.search(r"^\[tissue\]\s*$", text, re.MULTILINE):
        text = re.sub(r"^(\[tissue\]\s*)$", lambda m: f"{m.group(1)}\nthickness_mm = {value}"
                      f"{comment}", text, count=1, flags=re.MULTILINE)
    else:
        raise InputError(f"{path}: no [tissue] table to write thickness_mm into")
    atomic_write_bytes(path, text.encode("utf-8"))
