"""Discretisation error of the exit error: the same run at successively halved resolution.

Level k of a scenario halves, k times, the background particle spacing h, the needle
zone's spacing h_n (with the track zones' h_t) and the insertion step theta (each
insertion step IS = R theta is a track point, so the track's point spacing refines with
the particles). With e_k the exit
error (mm) at level k and a refinement ratio of 2,

    observed order   p = log2(|e_{k-2} - e_{k-1}| / |e_{k-1} - e_k|)
    Richardson       e* = e_k + (e_k - e_{k-1}) / (2^p - 1),   error |e* - e_k|

(Roache, *Verification and Validation in Computational Science and Engineering*, 1998,
ch. 5), used where the differences keep their sign (monotone convergence) and shrink at an
order p >= ``MIN_ORDER``. Otherwise (oscillating or stagnating values) the
estimate is the finest level's value and its error the last difference, |e_k - e_{k-1}|,
which is also what a single figure's "resolution error" means: the difference to the next
finer level.

A figure is converged when the last difference is within ``resolution_tolerance_mm``,
max(0.05 mm, 2 %). One that is not gets its range across the levels and the measured
reason: a level that failed, differences that do not shrink, or a track that runs so
close under the surface (``InsertionResult.track_depth_mm`` below ``GRAZING_DEPTH_FRACTION``
of the needle radius) that the needle meets the surface at a grazing angle, where a
small change of depth moves the exit point by millimetres, material that folds inside
an integration cell (``TissueLoad.min_subcell_jacobian`` <= 0), which the cell's own
det F does not show, or an entry whose displacement
(``InsertionResult.entry_displacement_mm``) does not settle either (``unsettled_entry``:
held at one material point, a point constraint, which in 2D has no limit as the particles
refine; held over a radius the coarse particles do not resolve).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from stitchsim.errors import ConvergenceError, InputError
from stitchsim.resolution import REFINEMENTS, refined, resolution_label, same_step
from stitchsim.scenario import Scenario, estimated_particle_count

#: A figure converges when its change under halving is at most max(this, ...) mm ...
RESOLUTION_TOL_MM = 0.05
#: ... or this fraction of it.
RESOLUTION_TOL_FRACTION = 0.02
#: Richardson extrapolation only for differences that shrink at least at this order.
MIN_ORDER = 0.5
#: A track shallower than this fraction of the needle radius exits at a grazing angle.
GRAZING_DEPTH_FRACTION = 0.25
#: Most refinement levels ``convergence_study`` runs (level 0 included).
MAX_LEVELS = 5
#: What a needle zone finer than the scenario's that fails at the first step means when
#: the tissue is SVK.
NEEDLE_ZONE_FAILURE = ("a needle zone finer than the default has no equilibrium at the "
                       "entry with SVK, which loses ellipticity under the compression the "
                       "finer zone resolves beside the entry: use tissue.material = "
                       "\"neo-hookean\" (the default), or refine the track zones only "
                       "(--refine track; docs/convergence.md)")

Progress = Callable[[int, int, str], None]


def resolution_tolerance_mm(exit_error_mm: float) -> float:
    """max(0.05 mm, 2 % of the figure): how far a converged figure may move under halving.

    Args:
        exit_error_mm: the figure, mm.

    Returns:
        The tolerance, mm.
    """
    return max(RESOLUTION_TOL_MM, RESOLUTION_TOL_FRACTION * abs(exit_error_mm))


@dataclass(frozen=True)
class ConvergenceLevel:
    """One resolution of a convergence study: its spacings (mm), step (rad), particle
    count, and the run's exit error (mm), track depth (mm) and wall time (s); a run that
    failed has ``failure`` and no exit error.

    Attributes:
        level: the refinement level, 0 = the scenario's own resolution.
        spacing_mm: the background particle spacing h, mm.
        needle_spacing_mm: the needle zone's spacing h_n, mm.
        step_rad: the insertion step theta, rad.
        particles: the estimated particle count.
        exit_error_mm: the run's exit error, mm; None if it failed.
        track_depth_mm: the run's track depth (``InsertionResult.track_depth_mm``), mm;
            None if it failed.
        wall_time_s: the run's wall time, s.
        failure: why the run failed; None if it did not.
        min_subcell_jacobian: the smallest det F over the integration's sub-cells and
            steps (``TissueLoad``); None if the run failed.
        track_spacing_mm: the track zones' spacing, mm.
        entry_displacement_mm: how far the entry's material point moved, mm; None if the
            run failed.
    """

    level: int
    spacing_mm: float
    needle_spacing_mm: float
    step_rad: float
    particles: int
    exit_error_mm: float | None
    track_depth_mm: float | None
    wall_time_s: float
    failure: str | None = None
    min_subcell_jacobian: float | None = None
    track_spacing_mm: float | None = None  # needle_spacing_mm where there are no track zones
    entry_displacement_mm: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The level's fields as a dict."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Richardson:
    """The extrapolated figure of three levels or more: observed order p (None: fewer than
    three levels, or differences that vanish, change sign or do not shrink at order
    ``MIN_ORDER``),
    estimate e* (mm) and its error (mm).

    Attributes:
        order: the observed order p (dimensionless), or None as above.
        estimate_mm: e*, or the finest value where there is no order, mm.
        error_mm: |e* - e_k|, or the last difference where there is no order (inf for a
            single value), mm.
    """

    order: float | None
    estimate_mm: float
    error_mm: float


def richardson(values_mm: list[float]) -> Richardson:
    """Observed order and extrapolation of values at refinement ratio 2 (module docstring);
    with fewer than three values, or no usable order, the finest value and the last
    difference.

    Args:
        values_mm: the figure at levels 0, 1, ..., coarsest first, mm (at least one).

    Returns:
        The ``Richardson`` fit of the last three values.

    Raises:
        ValueError: ``values_mm`` is empty.
    """
    if not values_mm:
        raise ValueError("richardson needs at least one value")
    finest = values_mm[-1]
    if len(values_mm) == 1:
        return Richardson(None, finest, math.inf)
    last = abs(values_mm[-1] - values_mm[-2])
    if len(values_mm) >= 3:
        before = abs(values_mm[-2] - values_mm[-3])
        monotone = (values_mm[-1] - values_mm[-2]) * (values_mm[-2] - values_mm[-3]) > 0.0
        if monotone and before > last * 2.0**MIN_ORDER:
            order = math.log2(before / last)
            estimate = finest + (values_mm[-1] - values_mm[-2]) / (2.0**order - 1.0)
            return Richardson(order, estimate, abs(estimate - finest))
    return Richardson(None, finest, last)


@dataclass(frozen=True)
class ConvergenceStudy:
    """A scenario's exit error (mm) under ``plan`` at successive resolutions, and the verdict.

    ``converged``: the last two levels agree within ``resolution_tolerance_mm``;
    ``estimate_mm`` +- ``error_mm``: the Richardson estimate where the order is usable,
    else the finest value and the last difference; ``range_mm``: the exit errors' span
    over the levels; ``default_error_mm``: level 0's difference to level 1 (the resolution
    error of a figure quoted at the scenario's own resolution); ``reason``: why not
    converged (empty when converged). ``plan_on_finer_mm``: a plan (``plan`` other than
    none and closed-loop) made at level 0 and executed on level 1's model (with ``all``:
    both spacings halved, the same step, since the plan's poses are per step), or None.

    Attributes:
        scenario: the scenario's name.
        plan: the plan run at every level (``runner.PLANS``).
        levels: the levels run, level 0 first.
        converged: see above.
        estimate_mm: see above, mm; None where a level failed.
        error_mm: see above, mm; None where a level failed.
        order: the observed order p (dimensionless), None where not usable.
        range_mm: (min, max) exit error over the levels that ran, mm; None with fewer
            than two.
        default_error_mm: see above, mm; None where level 0 or 1 failed.
        reason: see above.
        plan_on_finer_mm: see above, mm.
        refine: the ``REFINEMENTS`` name the levels halve.
    """

    scenario: str
    plan: str
    levels: tuple[ConvergenceLevel, ...]
    converged: bool
    estimate_mm: float | None
    error_mm: float | None
    order: float | None
    range_mm: tuple[float, float] | None
    default_error_mm: float | None
    reason: str
    plan_on_finer_mm: float | None = None
    refine: str = "all"
    #: what holds whether or not the figure converged: material that folds inside cells
    warning: str = ""

    def verdict(self) -> str:
        """One line: "converged: 1.90 +- 0.01 mm" or "not converged: the exit ranges ..."."""
        if self.converged:
            order = "" if self.order is None else f", observed order {self.order:.2f}"
            note = f" (but {self.warning})" if self.warning else ""
            return (f"converged: {self.estimate_mm:.3f} \u00b1 {self.error_mm:.3f} mm{order}"
                    f"{note}")
        if self.range_mm is None:
            return f"not converged: {self.reason}"
        lo, hi = self.range_mm
        return (f"not converged: the exit error ranges {lo:.3f}\u2013{hi:.3f} mm across "
                f"resolutions ({self.reason})")

    def to_dict(self) -> dict[str, Any]:
        """The study as JSON-ready data, with its levels and ``verdict()``."""
        return {"scenario": self.scenario, "plan": self.plan, "refine": self.refine,
                "levels": [lv.to_dict() for lv in self.levels],
                "converged": self.converged, "estimate_mm": self.estimate_mm,
                "error_mm": self.error_mm, "order": self.order,
                "range_mm": None if self.range_mm is None else list(self.range_mm),
                "default_error_mm": self.default_error_mm, "reason": self.reason,
                "plan_on_finer_mm": self.plan_on_finer_mm, "warning": self.warning,
                "verdict": self.verdict()}


def is_grazing(track_depth_mm: float, radius_mm: float) -> bool:
    """Whether a track this deep under the surface (mm) meets it at a grazing angle for a
    needle of this radius (mm): shallower than ``GRAZING_DEPTH_FRACTION`` of it."""
    return track_depth_mm < GRAZING_DEPTH_FRACTION * radius_mm


def settles(values_mm: list[float]) -> bool:
    """Whether a quantity's changes under halving shrink: its last change is within
    ``RESOLUTION_TOL_MM``, or (three levels or more) the changes shrink monotonically."""
    last = abs(values_mm[-1] - values_mm[-2])
    if last <= RESOLUTION_TOL_MM:
        return True
    return len(values_mm) >= 3 and richardson(values_mm).order is not None


def unsettled_entry(scenario: Scenario, entry_mm: list[float | None]) -> str | None:
    """Why the entry makes a figure move, where its displacement
    (``InsertionResult.entry_displacement_mm``, one per level) does not ``settle`` either;
    None where it does. Held at its material point it is a point constraint, which in 2D
    has no limit as the particles refine; held over a radius finer than the needle zone's
    particles, the coarse levels do not resolve its hold."""
    if any(e is None for e in entry_mm) or settles(entry_mm):  # type: ignore[arg-type]
        return None
    moved = " / ".join(f"{e:.3f}" for e in entry_mm)
    radius, spacing = scenario.needle.entry_radius_mm, scenario.tissue.needle_spacing_mm
    if not radius:
        return ("the entry's material point, held on the needle (a point constraint, which "
                f"has no limit as the particles refine), does not settle either: it moves "
                f"{moved} mm")
    unresolved = (f", finer than the needle zone's {spacing:g} mm particles"
                  if radius < spacing else "")
    return (f"the entry, held over a {radius:g} mm radius{unresolved}, does not settle "
            f"either: it moves {moved} mm")


def check_levels(scenario: Scenario, levels: int, refine: str = "all") -> None:
    """InputError unless 2 <= levels <= MAX_LEVELS and every level is a valid scenario
    (within ``MAX_PARTICLES``, needle zone within the track's segment; checked before any
    work).

    Args:
        scenario: level 0.
        levels: how many levels, 0 .. levels - 1.
        refine: a ``REFINEMENTS`` name.

    Raises:
        InputError: ``levels`` is not an integer in [2, ``MAX_LEVELS``], ``refine`` is
            unknown, or a level is not a valid model.
    """
    if not isinstance(levels, int) or not 2 <= levels <= MAX_LEVELS:
        raise InputError("convergence_study", "levels",
                         f"must be an integer in [2, {MAX_LEVELS}], got {levels!r}")
    for level in range(1, levels):
        try:
            refined(scenario, level, refine)
        except InputError as exc:
            raise InputError("convergence_study", "levels",
                             f"level {level} (the scenario's "
                             f"{', '.join(REFINEMENTS[refine])} / 2^{level}) is not a valid "
                             f"model: {exc.field}: {exc.problem}; ask for fewer levels"
                             ) from None


def convergence_study(scenario: Scenario, levels: int = 3, plan: str = "none",
                      refine: str = "all",
                      progress: Callable[[str], Progress | None] | None = None,
                      log: Callable[[str], None] | None = None) -> ConvergenceStudy:
    """Run ``scenario`` at successively halved resolution and judge the exit error's
    convergence (module docstring).

    Args:
        scenario: level 0 (its own resolution).
        levels: how many levels, 0 .. levels - 1.
        plan: one of ``runner.PLANS``; a planned level 0's plan is also executed on the
            finer levels.
        refine: what each level halves (``REFINEMENTS``: "all", "spacings", "background",
            "needle-zone", "track").
        progress: ``progress(label)`` gives each run's progress callback.
        log: called with one line per finished level.

    Returns:
        The ``ConvergenceStudy``: per level the particles, exit error (mm), track depth
        (mm) and time (s); the verdict, estimate and resolution error (mm), or the range
        and the reason. A level whose run does not converge is a failed level, not an
        exception.

    Raises:
        InputError: an unknown plan or refinement, or levels out of range or not valid
            models (``check_levels``).
    """
    from stitchsim.planning.runner import PLANS, run_plan

    if plan not in PLANS:
        raise InputError("convergence_study", "plan", f"must be one of {', '.join(PLANS)}, "
                         f"got {plan!r}")
    check_levels(scenario, levels, refine)
    runs: list[ConvergenceLevel] = []
    for level in range(levels):
        s = refined(scenario, level, refine)
        t = s.tissue
        track = min(t.track_spacing_mm, t.needle_spacing_mm)
        label = f"level {level} of 0-{levels - 1}: {resolution_label(s)}"
        started = time.perf_counter()
        particles = int(estimated_particle_count(s))
        try:
            result = run_plan(s, plan, progress=progress(label) if progress else None)
        except ConvergenceError as exc:
            runs.append(ConvergenceLevel(level, t.spacing_mm, t.needle_spacing_mm,
                                         s.needle.step_rad, particles, None, None,
                                         time.perf_counter() - started, str(exc),
                                         track_spacing_mm=track))
        else:
            runs.append(ConvergenceLevel(level, t.spacing_mm, t.needle_spacing_mm,
                                         s.needle.step_rad, particles, result.exit_error_mm,
                                         result.track_depth_mm, result.wall_time_s,
                                         min_subcell_jacobian=None if result.tissue_load is None
                                         else result.tissue_load.min_subcell_jacobian,
                                         track_spacing_mm=track,
                                         entry_displacement_mm=result.entry_displacement_mm))
        if log:
            lv = runs[-1]
            what = (f"exit error {lv.exit_error_mm:.4f} mm, track depth "
                    f"{lv.track_depth_mm:.2f} mm" if lv.failure is None
                    else f"failed: {lv.failure}")
            log(f"  {label}: {particles} particles, {what}, {lv.wall_time_s:.1f} s")
    transfer = None
    if plan in ("open-loop", "iterative") and runs[0].failure is None:
        # the plan's poses are per insertion step: the finer model keeps the step
        finer = refined(scenario, 1, same_step(refine))
        label = f"the level-0 plan executed on the model at {resolution_label(finer, step=False)}"
        try:
            transfer = run_plan(scenario, plan, true_tissue=finer,
                                progress=progress(label) if progress else None).exit_error_mm
        except ConvergenceError as exc:
            if log:
                log(f"  {label}: failed: {exc}")
        else:
            if log:
                log(f"  {label}: exit error {transfer:.4f} mm")
    return judge(scenario, plan, runs, transfer, refine)


def judge(scenario: Scenario, plan: str, runs: list[ConvergenceLevel],
          plan_on_finer_mm: float | None = None, refine: str = "all") -> ConvergenceStudy:
    """The verdict of a study's levels (module docstring).

    Args:
        scenario: level 0 (its name and needle radius, mm, are used).
        plan: the plan the levels ran.
        runs: the levels, level 0 first, at least two.
        plan_on_finer_mm: the level-0 plan's exit error on level 1's model, mm; None: none.
        refine: the ``REFINEMENTS`` name the levels halve.

    Returns:
        The ``ConvergenceStudy``.
    """
    failed = [lv for lv in runs if lv.failure is not None]
    values = [lv.exit_error_mm for lv in runs if lv.failure is None]
    span = (min(values), max(values)) if len(values) >= 2 else None
    default_error = (abs(runs[0].exit_error_mm - runs[1].exit_error_mm)
                     if len(runs) > 1 and not runs[0].failure and not runs[1].failure
                     else None)
    folded = [lv for lv in runs if lv.min_subcell_jacobian is not None
              and lv.min_subcell_jacobian <= 0.0]
    fold = ""
    if folded:
        worst = min(folded, key=lambda lv: lv.min_subcell_jacobian)
        fold = (f"the material folds inside integration cells (sub-cell det F "
                f"{worst.min_subcell_jacobian:.3g} at level {worst.level}), which the cells' "
                "own det F does not show")
    common = dict(scenario=scenario.name, plan=plan, levels=tuple(runs), range_mm=span,
                  default_error_mm=default_error, plan_on_finer_mm=plan_on_finer_mm,
                  refine=refine, warning=fold)
    if failed:
        first = failed[0]
        reason = f"level {first.level} failed: {first.failure}"
        if (first.needle_spacing_mm < runs[0].needle_spacing_mm
                and "insertion step 1:" in first.failure and scenario.tissue.material == "svk"):
            reason += f"; {NEEDLE_ZONE_FAILURE}"
        return ConvergenceStudy(converged=False, estimate_mm=None, error_mm=None, order=None,
                                reason=reason, **common)
    fit = richardson(values)
    last_change = abs(values[-1] - values[-2])
    converged = last_change <= resolution_tolerance_mm(values[-1])
    reason = ""
    if not converged:
        radius = scenario.needle.radius_mm
        depth = min(lv.track_depth_mm for lv in runs)
        reasons = []
        if is_grazing(depth, radius):
            reasons.append(f"the track runs only {depth:.2f} mm under the surface (needle "
                           f"radius {radius:g} mm): a grazing exit, which a small change of "
                           "depth moves by millimetres")
        if fold:
            reasons.append(fold)
        entry = unsettled_entry(scenario, [lv.entry_displacement_mm for lv in runs])
        if entry:
            reasons.append(entry)
        if len(values) >= 3 and fit.order is None:
            changes = ", ".join(f"{abs(b - a):.3f}" for a, b in zip(values, values[1:],
                                                                      strict=False))
            reasons.append(f"the changes under halving ({changes} mm) do not shrink "
                           "monotonically")
        reasons.append(f"the last halving moved it by {last_change:.3f} mm > "
                       f"{resolution_tolerance_mm(values[-1]):.3f} mm")
        reason = "; ".join(reasons)
    return ConvergenceStudy(converged=converged, estimate_mm=fit.estimate_mm,
                            error_mm=max(fit.error_mm, 0.0), order=fit.order, reason=reason,
                            **common)
