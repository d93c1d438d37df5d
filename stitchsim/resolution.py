"""What a finer model is: the scenario with some of its resolution's lengths halved.

The resolution of a scenario is four lengths: the background particle spacing
(``tissue.spacing_mm``), the needle zone's (``tissue.needle_spacing_mm``), the track zones'
(``tissue.track_spacing_mm``, along the needle's path) and the insertion step
(``needle.step_rad``, one track point per step). A refinement names the ones a level
halves; ``stitchsim converge`` and ``table1 --refine`` measure the exit error's change
under it, and ``plan-stitch`` executes its chosen plan on the next finer model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stitchsim.errors import InputError

if TYPE_CHECKING:  # the command line reads REFINEMENTS without loading the model
    from stitchsim.scenario import Scenario

#: What a level halves (``refined``): the resolution's lengths, all or some of them.
#: ``track``: the track zones (``scenario.track_zones``), the needle zone but for the
#: entry's neighbourhood (where SVK refined has no equilibrium, docs/convergence.md);
#: ``path``: the track zones and the insertion step together.
REFINEMENTS: dict[str, tuple[str, ...]] = {
    "all": ("tissue.spacing_mm", "tissue.needle_spacing_mm", "tissue.track_spacing_mm",
            "needle.step_rad"),
    "spacings": ("tissue.spacing_mm", "tissue.needle_spacing_mm", "tissue.track_spacing_mm"),
    "background": ("tissue.spacing_mm",),
    "needle-zone": ("tissue.needle_spacing_mm", "tissue.track_spacing_mm"),
    "track": ("tissue.track_spacing_mm",),
    "path": ("tissue.track_spacing_mm", "needle.step_rad"),
}
#: The refinements that halve the step, and the same ones without it (``same_step``).
_WITHOUT_STEP = {"all": "spacings", "path": "track"}


def same_step(refine: str) -> str:
    """The refinement a plan made at level 0 is executed on: ``refine`` without the
    insertion step (a plan's poses are per insertion step, so the finer model keeps it).

    Args:
        refine: a ``REFINEMENTS`` name.

    Returns:
        A ``REFINEMENTS`` name (``refine`` itself where it keeps the step).
    """
    return _WITHOUT_STEP.get(refine, refine)


def check_refinement(refine: str, source: str = "refined") -> None:
    """Refuse a name that is not a refinement.

    Args:
        refine: the name given.
        source: the function or option it was given to (the error's source).

    Raises:
        InputError: ``refine`` is not a ``REFINEMENTS`` name.
    """
    if refine not in REFINEMENTS:
        raise InputError(source, "refine",
                         f"must be one of {', '.join(REFINEMENTS)}, got {refine!r}")


def refined(scenario: Scenario, level: int, refine: str = "all") -> Scenario:
    """``scenario`` with the fields ``REFINEMENTS[refine]`` divided by 2^level (``all``:
    the three particle spacings, background, needle zone and track zones, and the
    insertion step); level 0 is the scenario.

    Args:
        scenario: level 0.
        level: the number of halvings, >= 0.
        refine: a ``REFINEMENTS`` name.

    Returns:
        The refined ``Scenario`` (``scenario`` itself at level 0).

    Raises:
        InputError: ``refine`` is not a ``REFINEMENTS`` name, or the refined scenario is
            not valid (e.g. too many particles).
    """
    check_refinement(refine)
    if level == 0:
        return scenario
    values: dict[str, float] = {}
    for dotted in REFINEMENTS[refine]:
        section, name = dotted.split(".")
        values[dotted] = getattr(getattr(scenario, section), name) * 2.0**-level
    return scenario.with_values(**values)


def resolution_error_mm(here_mm: float | None, finer_mm: float | None) -> float | None:
    """A figure's resolution error: |its value - its value on the next finer model| (mm);
    None where either is missing (a run that failed).

    Args:
        here_mm: the figure at the scenario's resolution, mm.
        finer_mm: the same figure on the finer model, mm.

    Returns:
        The difference, mm, or None.
    """
    return None if here_mm is None or finer_mm is None else abs(here_mm - finer_mm)


def resolution_label(scenario: Scenario, step: bool = True) -> str:
    """The scenario's resolution in one phrase: "spacing 2.5 / 0.625 / 0.625 mm, step 0.08
    rad" (background / needle zone / track zones; without ``step`` the spacings only)."""
    t = scenario.tissue
    text = (f"spacing {t.spacing_mm:g} / {t.needle_spacing_mm:g} / "
            f"{min(t.track_spacing_mm, t.needle_spacing_mm):g} mm")
    return f"{text}, step {scenario.needle.step_rad:g} rad" if step else text
