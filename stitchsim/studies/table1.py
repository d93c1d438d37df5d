"""The paper's Table 1 reproduced: unplanned vs planned (open-loop) exit error, four objects,
and what the product adds: the best that centre motion alone reaches (the stored verdict,
``stitchsim.studies.verdict``) and the plan with counter-traction (``plan_stitch``: the least
invasive grasp candidate that meets the tolerance), each with what it does to the tissue
(``TissueLoad``).

With a refinement (``table1(..., refine="background")``) every column is also computed at
the next finer level (``convergence.refined``, level 1): its resolution error is the
difference to that level, and where that exceeds ``resolution_tolerance_mm`` the column
gets its range [min, max] over the two levels and the measured reason
(``Table1Row.range_reason``), and the tables show the range, not the figure; the planned
and counter-traction plans made at the scenario's resolution are also executed on the
finer model (``*_on_finer_mm``).

The counter-traction plan is ``plan-stitch``'s: the least invasive grasp candidate that
meets the tolerance, at the scenario's resolution and on the finer model of its check: the
table's refinement where it has one (so the column's plan holds on the finer model it is
shown on), else ``plan_stitch.RESOLUTION_CHECK``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from stitchsim.errors import ConvergenceError, outcome_of
from stitchsim.insertion import InsertionResult
from stitchsim.insertion.result import count_ends, over_force_limit
from stitchsim.planning.names import STITCH_TOL_MM
from stitchsim.planning.plan_stitch import (
    RESOLUTION_CHECK,
    Outcome,
    best_outcome,
    by_invasiveness,
    check_on_finer,
    grasp_candidates,
    grasp_outcome,
)
from stitchsim.planning.runner import run_plan
from stitchsim.pool import map_ordered
from stitchsim.resolution import refined, resolution_error_mm, same_step
from stitchsim.scenario import GraspSpec, Scenario, load_scenario
from stitchsim.studies.convergence import is_grazing, resolution_tolerance_mm, unsettled_entry
from stitchsim.studies.verdict import CentreVerdict

#: Table 1 of Heydari Khabbaz & Patriciu (2011): (unplanned, planned) exit error, mm.
PAPER_TABLE1_MM = {
    "10x10": (1.89, 0.01),
    "5x10": (3.00, 0.05),
    "4x10": (3.58, 0.02),
    "3x10": (4.35, 0.01),
}
SCENARIO_FILES = {key: f"block_{key}.toml" for key in PAPER_TABLE1_MM}
#: ``table1``'s default check: the table's own refinement, else ``RESOLUTION_CHECK``
TABLE_CHECK = "table"


@dataclass
class Table1Row:
    """One object of Table 1: our exit errors beside the paper's, and the runs behind them.

    Attributes:
        object: the object's name ("10x10", ...).
        unplanned_mm: the unplanned exit error, mm (None: the run failed).
        planned_mm: the open-loop planned exit error, mm (None: the run failed).
        paper_unplanned_mm: the paper's unplanned exit error, mm.
        paper_planned_mm: the paper's planned exit error, mm.
        failure: why the unplanned or planned run failed ("; "-joined); "" if neither did.
        unplanned: the unplanned insertion (None: failed).
        planned: the planned insertion (None: failed).
    """

    object: str
    unplanned_mm: float | None
    planned_mm: float | None
    paper_unplanned_mm: float
    paper_planned_mm: float
    failure: str = ""
    unplanned: InsertionResult | None = None
    planned: InsertionResult | None = None
    #: the stored centre-only verdict (None: no verdict file)
    centre_only: CentreVerdict | None = None
    #: the chosen counter-traction plan (None: no candidate met the tolerance)
    countertraction: Outcome | None = None
    #: column -> its exit error (mm) at the next finer level (None: failed); empty without
    #: a refinement
    finer_mm: dict[str, float | None] = field(default_factory=dict)
    #: column ("planned", "countertraction") -> the plan made here, executed on the finer
    #: model (mm; None: failed)
    on_finer_mm: dict[str, float | None] = field(default_factory=dict)
    #: why a run at the finer level failed (its columns then have no resolution error)
    finer_failure: str = ""
    #: column -> its insertion at the next finer level (None: failed); empty without a
    #: refinement
    finer_runs: dict[str, InsertionResult | None] = field(default_factory=dict)

    def value_mm(self, column: str) -> float | None:
        """The exit error (mm) of ``column`` (``COLUMNS``) at the scenario's resolution."""
        return {"unplanned": self.unplanned_mm, "planned": self.planned_mm,
                "countertraction": self.countertraction_mm}[column]

    def resolution_error_mm(self, column: str) -> float | None:
        """|value - value at the next finer level| (mm); None without both."""
        return resolution_error_mm(self.value_mm(column), self.finer_mm.get(column))

    def range_mm(self, column: str) -> tuple[float, float] | None:
        """[min, max] over the two levels where the resolution error exceeds
        ``resolution_tolerance_mm`` (the figure is not converged), else None."""
        error = self.resolution_error_mm(column)
        here, finer = self.value_mm(column), self.finer_mm.get(column)
        if error is None or error <= resolution_tolerance_mm(finer):
            return None
        return (min(here, finer), max(here, finer))

    def run(self, column: str) -> InsertionResult | None:
        """The insertion of ``column`` (``COLUMNS``) at the scenario's resolution."""
        c = self.countertraction
        return {"unplanned": self.unplanned, "planned": self.planned,
                "countertraction": None if c is None else c.result}[column]

    def range_reason(self, column: str) -> str | None:
        """Why ``column`` is not converged (None where it is, or has no finer level),
        measured on its two insertions: a grazing exit (``convergence.is_grazing``),
        material folded inside cells (sub-cell det F <= 0), a plan that misses its
        tolerance at both levels; where none of those, the entry that does not settle
        between them (``convergence.unsettled_entry``), else the change itself."""
        span = self.range_mm(column)
        if span is None:
            return None
        runs = [r for r in (self.run(column), self.finer_runs.get(column)) if r is not None]
        reasons = []
        if runs:
            radius = runs[0].scenario.needle.radius_mm
            depth = min(r.track_depth_mm for r in runs)
            if is_grazing(depth, radius):
                reasons.append(f"a grazing exit (the track runs {depth:.2f} mm under the "
                               "surface)")
            folds = [r.tissue_load.min_subcell_jacobian for r in runs
                     if r.tissue_load is not None
                     and r.tissue_load.min_subcell_jacobian is not None]
            if folds and min(folds) <= 0.0:
                reasons.append(f"the material folds inside cells (sub-cell det F "
                               f"{min(folds):.3g})")
        if column != "unplanned" and span[0] > STITCH_TOL_MM:
            reasons.append(f"the plan misses {STITCH_TOL_MM:g} mm at both resolutions, by "
                           "an amount that depends on the resolution")
        if not reasons and len(runs) == 2:
            entry = unsettled_entry(runs[0].scenario, [r.entry_displacement_mm for r in runs])
            if entry:
                reasons.append(entry)
        if not reasons:
            reasons.append(f"it moves {span[1] - span[0]:.3f} mm under the halving")
        return "; ".join(reasons)

    #: what ended the unplanned and planned insertions that raised (``END_REASONS``;
    #: those with a result say it in their ``end_reason``)
    unplanned_end: str | None = None
    planned_end: str | None = None

    def ends(self) -> dict[str, str | None]:
        """What ended each of the row's insertions (``END_REASONS``; None: not run)."""
        c = self.countertraction
        return {"unplanned": self.unplanned.end_reason if self.unplanned
                else self.unplanned_end,
                "planned": self.planned.end_reason if self.planned else self.planned_end,
                "countertraction": None if c is None else c.end}

    @property
    def centre_only_best_mm(self) -> float | None:
        """The stored centre-only verdict's best exit error, mm (None: no verdict)."""
        return None if self.centre_only is None else self.centre_only.best_mm

    @property
    def countertraction_mm(self) -> float | None:
        """The counter-traction plan's exit error, mm (None: no plan, or it failed)."""
        c = self.countertraction
        return None if c is None else c.exit_error_mm

    @property
    def reduction_pct(self) -> float | None:
        """The planned reduction 1 - planned / unplanned, %; None without both."""
        if self.unplanned_mm is None or self.planned_mm is None or self.unplanned_mm == 0:
            return None
        return 100.0 * (1.0 - self.planned_mm / self.unplanned_mm)

    def to_dict(self) -> dict:
        """The row as JSON-ready data (errors mm, grasp position mm and force N, the tissue
        loads) and, with a refinement, the resolution errors and the plans on the finer
        model."""
        out = {
            "object": self.object,
            "unplanned_mm": self.unplanned_mm,
            "planned_mm": self.planned_mm,
            "paper_unplanned_mm": self.paper_unplanned_mm,
            "paper_planned_mm": self.paper_planned_mm,
            "reduction_pct": self.reduction_pct,
            "centre_only_best_mm": self.centre_only_best_mm,
            "centre_only_verdict": None if self.centre_only is None else self.centre_only.text(),
            "countertraction_mm": self.countertraction_mm,
            "grasp_position_mm": None if self.countertraction is None
            else self.countertraction.grasp.position_mm,
            "grasp_force_N": None if self.countertraction is None
            else self.countertraction.grasp_force_N,
            "ends": self.ends(),
            "countertraction_over_limit": None if self.countertraction is None
            else over_force_limit(self.countertraction.grasp,
                                  self.countertraction.grasp_force_N),
            "tissue_load": {name: None if r is None or r.tissue_load is None
                            else r.tissue_load.to_dict() for name, r in (
                                ("unplanned", self.unplanned), ("planned", self.planned),
                                ("countertraction", None if self.countertraction is None
                                 else self.countertraction.result))},
        }
        if self.finer_mm:
            for column in COLUMNS:
                out[f"{column}_resolution_error_mm"] = self.resolution_error_mm(column)
                span = self.range_mm(column)
                if span is not None:
                    out[f"{column}_range_mm"] = list(span)
                    out[f"{column}_range_reason"] = self.range_reason(column)
            for column, value in self.on_finer_mm.items():
                out[f"{column}_on_finer_mm"] = value
            if self.finer_failure:
                out["finer_failure"] = self.finer_failure
        if self.failure:
            out["failure"] = self.failure
        return out


#: The columns that carry a resolution error.
COLUMNS = ("unplanned", "planned", "countertraction")


def paper_scenarios(folder: str | Path = "scenarios") -> dict[str, Scenario]:
    """The four objects of Table 1 by name, read from ``SCENARIO_FILES`` in ``folder``.

    Args:
        folder: the folder of the scenario files.

    Returns:
        "10x10", "5x10", "4x10", "3x10" -> its ``Scenario``.

    Raises:
        InputError: a scenario file is missing or not valid.
    """
    folder = Path(folder)
    return {key: load_scenario(folder / name) for key, name in SCENARIO_FILES.items()}


@dataclass(frozen=True)
class Job:
    """One Table 1 insertion: ``plan`` on ``scenario`` (with ``grasp``: a counter-traction
    candidate, ``grasp_outcome``), executed on ``true_tissue`` if given; ``column`` names
    what it fills ("none"/"open-loop"/"grasp" at the scenario's resolution, "finer:..." at
    the next finer level, "on-finer:..." a plan executed on the finer model); with
    ``candidate``, that counter-traction outcome's plan executed on the finer model of the
    refinement ``check`` (``check_on_finer``)."""

    key: str
    scenario: Scenario
    plan: str
    column: str
    grasp: GraspSpec | None = None
    true_tissue: Scenario | None = None
    candidate: Outcome | None = None
    check: str | None = None


def _run_job(job: Job) -> tuple[InsertionResult | Outcome | None, str, str | None]:
    """One Table 1 insertion (a pool worker): (result, "", None) or (None, why it failed,
    what ended it); a counter-traction candidate gives its ``Outcome``."""
    if job.candidate is not None:
        return check_on_finer(job.scenario, job.candidate, refine=job.check), "", None
    if job.grasp is not None:
        return grasp_outcome(job.scenario, job.grasp), "", None
    try:
        return run_plan(job.scenario, job.plan, true_tissue=job.true_tissue), "", None
    except ConvergenceError as exc:
        return None, f"{job.column}: {exc}", outcome_of(exc)


def table1(scenarios: dict[str, Scenario], workers: int | None = None,
           progress: Callable[[int, int, str], None] | None = None,
           verdicts: dict[str, CentreVerdict] | None = None,
           countertraction: bool = True, refine: str | None = None,
           check: str | None = TABLE_CHECK) -> list[Table1Row]:
    """Table 1: unplanned and open-loop planned insertions of each object and, with
    counter-traction, each grasp candidate of ``plan_stitch.grasp_candidates``, the
    longest runs first; the candidates that meet the tolerance are then executed on the
    finer model of ``check``, the least invasive first, until one holds there. A run
    that does not converge becomes a row with ``failure`` set
    (and None for its error), not an exception.

    Args:
        scenarios: the objects by name ("10x10", ...; ``paper_scenarios``).
        workers: processes (``stitchsim.pool``; None: the cores).
        progress: called as ``progress(done, total, message)`` after each run.
        verdicts: the stored centre-only verdicts by object (``verdict.read_verdicts``).
        countertraction: also plan each object with forceps.
        refine: a ``convergence.REFINEMENTS`` name: also each column at the next finer
            level and the plans executed on the finer model (module docstring); then the
            chosen counter-traction plan is planned at the finer level too.
        check: the refinement (``resolution.REFINEMENTS``) the counter-traction
            candidates are checked on (``plan_stitch.check_on_finer``); ``TABLE_CHECK``:
            ``refine`` where given, else ``plan_stitch.RESOLUTION_CHECK``; None: no check,
            the least invasive at the scenario's resolution.

    Returns:
        One ``Table1Row`` per object: exit errors (mm), ends, tissue loads, and with
        ``refine`` the resolution errors and the plans on the finer model.
    """
    if check == TABLE_CHECK:
        check = refine or RESOLUTION_CHECK
    finer = {key: refined(s, 1, refine) for key, s in scenarios.items()} if refine else {}
    # the model the level-0 plans are executed on: the finer one, at the plan's own step
    plan_model = ({key: refined(s, 1, same_step(refine)) for key, s in scenarios.items()}
                  if refine and same_step(refine) != refine else finer)
    # the longest first, so that no worker idles at the end: the finer models' plans, the
    # open-loop plans, the grasp candidates, the unplanned runs
    jobs: list[Job] = []
    for key, scenario in scenarios.items():
        if key in finer:
            jobs += [Job(key, finer[key], "open-loop", "finer:planned"),
                     Job(key, scenario, "open-loop", "on-finer:planned",
                         true_tissue=plan_model[key])]
    jobs += [Job(key, scenario, "open-loop", "open-loop") for key, scenario in scenarios.items()]
    if countertraction:
        jobs += [Job(key, scenario, "grasp", "grasp", grasp=spec)
                 for key, scenario in scenarios.items()
                 for spec in grasp_candidates(scenario)]
    jobs += [Job(key, finer[key], "none", "finer:unplanned") for key in finer]
    jobs += [Job(key, scenario, "none", "none") for key, scenario in scenarios.items()]
    results: dict[tuple[str, str], tuple[InsertionResult | None, str, str | None]] = {}
    grasped: dict[str, list[Outcome]] = {key: [] for key in scenarios}
    for job, outcome in zip(jobs, map_ordered(_run_job, jobs, workers, progress), strict=True):
        if job.grasp is not None:
            grasped[job.key].append(outcome[0])
        else:
            results[job.key, job.column] = outcome
    ranked = {key: by_invasiveness(grasped[key]) for key in scenarios}
    if check:  # the least invasive candidate that holds on the finer model is chosen
        pending = {key: 0 for key in scenarios if ranked[key]}  # the rank to check next
        while pending:
            checks = [Job(key, scenarios[key], "grasp", "check", candidate=ranked[key][rank],
                          check=check) for key, rank in pending.items()]
            for job, (checked, _, _) in zip(checks, map_ordered(_run_job, checks, workers,
                                                                progress), strict=True):
                key, rank = job.key, pending.pop(job.key)
                ranked[key][rank] = checked
                if checked.acceptable:
                    ranked[key].insert(0, ranked[key].pop(rank))
                elif rank + 1 < len(ranked[key]):
                    pending[key] = rank + 1
    chosen = {key: ranked[key][0] if ranked[key] else
              (best_outcome(grasped[key]) if grasped[key] else None) for key in scenarios}
    # the check's finer model is the table's (at the plan's step): its runs are the plans'
    checked_there = check is not None and refine is not None and (
        same_step(check) == same_step(refine))
    second: list[Job] = []
    for key, outcome in chosen.items():
        if key in finer and outcome is not None and outcome.exit_error_mm is not None:
            held_finer = dataclasses.replace(finer[key], grasp=outcome.grasp)
            second.append(Job(key, held_finer, "open-loop", "finer:countertraction"))
            if not (checked_there and outcome.holds_on_finer is not None):
                second.append(Job(key, scenarios[key], "grasp", "on-finer:countertraction",
                                  candidate=outcome, check=refine))
    if second:
        for job, outcome in zip(second, map_ordered(_run_job, second, workers, progress),
                                strict=True):
            results[job.key, job.column] = outcome
    rows = []
    for key in scenarios:
        paper_u, paper_p = PAPER_TABLE1_MM[key]
        (u, fail_u, end_u), (p, fail_p, end_p) = (results[key, "none"],
                                                  results[key, "open-loop"])
        failure = "; ".join(f for f in (fail_u, fail_p) if f)
        finer_mm: dict[str, float | None] = {}
        on_finer_mm: dict[str, float | None] = {}
        finer_runs: dict[str, InsertionResult | None] = {}
        whys = []
        if key in finer:
            for column in COLUMNS:
                got = results.get((key, f"finer:{column}"))
                finer_runs[column] = None if got is None else got[0]
                finer_mm[column] = None if got is None or got[0] is None \
                    else got[0].exit_error_mm
            got = results.get((key, "on-finer:planned"))
            on_finer_mm["planned"] = None if got is None or got[0] is None \
                else got[0].exit_error_mm
            c = chosen[key]
            got = results.get((key, "on-finer:countertraction"))
            if got is not None:  # run apart: not checked on this finer model
                c = got[0]
            on_finer_mm["countertraction"] = None if c is None else c.on_finer_mm
            if c is not None and c.on_finer_mm is None and c.finer_note:
                whys.append(f"on-finer:countertraction: {c.finer_note}")
        finer_failure = "; ".join([why for (k, col), (_, why, _) in results.items()
                                   if k == key and why and col.startswith(("finer:", "on-finer:"))]
                                  + whys)
        rows.append(Table1Row(key, u.exit_error_mm if u else None,
                              p.exit_error_mm if p else None, paper_u, paper_p, failure, u, p,
                              (verdicts or {}).get(key), chosen[key], finer_mm, on_finer_mm,
                              finer_failure, finer_runs, unplanned_end=end_u,
                              planned_end=end_p))
    return rows


def count_table_ends(rows: list[Table1Row]) -> dict[str, dict[str, int]]:
    """Per column (unplanned, planned, counter-traction), how the rows' insertions ended
    (``count_ends``: exits, tears, left-tissue ends, exits not reached and numerical
    failures apart).

    Args:
        rows: the ``table1`` rows.

    Returns:
        Column -> end reason -> count.
    """
    columns = ("unplanned", "planned", "countertraction")
    return {c: count_ends(r.ends()[c] for r in rows) for c in columns}


def _limit_lines(rows: list[Table1Row]) -> list[str]:
    """The objects whose counter-traction column shows a plan over the grasp force limit
    (no candidate met the tolerance within it: the best one is shown)."""
    out = []
    for r in rows:
        c = r.countertraction
        over = None if c is None else over_force_limit(c.grasp, c.grasp_force_N)
        if over:
            out.append(f"{r.object}: counter-traction not met: {over}")
    return out


def _ends_lines(rows: list[Table1Row]) -> list[str]:
    return [f"{column} insertions ended: " + ", ".join(f"{v} {k}" for k, v in ends.items())
            for column, ends in count_table_ends(rows).items()]


def _fmt(value: float | None, digits: int = 3) -> str:
    return "failed" if value is None else f"{value:.{digits}f}"


#: Marks a figure that is not converged: the tables show its range, the notes its reason.
NOT_CONVERGED = "\u2020"
#: Digits of a range: a figure that is not converged is never quoted to 0.0001 mm.
RANGE_DIGITS = 2


def _with_error(r: Table1Row, column: str, digits: int) -> str:
    """The column's figure, "± its resolution error" where the table has a finer level
    ("± ?" where that level failed); where it is not converged, its range over the two
    levels (``RANGE_DIGITS``) and ``NOT_CONVERGED``."""
    value = r.value_mm(column)
    text = _fmt(value, digits)
    if not r.finer_mm or value is None:
        return text
    span = r.range_mm(column)
    if span is not None:
        return f"{span[0]:.{RANGE_DIGITS}f}\u2013{span[1]:.{RANGE_DIGITS}f} {NOT_CONVERGED}"
    error = r.resolution_error_mm(column)
    return f"{text} \u00b1 {'?' if error is None else f'{error:.{digits}f}'}"


def _range_lines(rows: list[Table1Row]) -> list[str]:
    """One line per figure that is not converged: its range and the measured reason."""
    names = {"unplanned": "unplanned", "planned": "planned",
             "countertraction": "counter-traction"}
    out = []
    for r in rows:
        for column in COLUMNS:
            span = r.range_mm(column)
            if span is not None:
                out.append(f"{NOT_CONVERGED} {r.object} {names[column]}: not converged, "
                           f"{span[0]:.3f}\u2013{span[1]:.3f} mm with both levels: "
                           f"{r.range_reason(column)}")
    return out


def _opt(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _loads(r: Table1Row, field: str, digits: int) -> str:
    """``field`` of the tissue load: unplanned / planned / counter-traction."""
    runs = (r.unplanned, r.planned,
            None if r.countertraction is None else r.countertraction.result)
    return " / ".join("-" if x is None or x.tissue_load is None
                      else f"{getattr(x.tissue_load, field):.{digits}f}" for x in runs)


def _grasp(r: Table1Row) -> tuple[str, str, str]:
    c = r.countertraction
    if c is None:
        return "-", "-", "-"
    return (_with_error(r, "countertraction", 4) if c.exit_error_mm is not None else "failed",
            f"{c.grasp.position_mm:.2f}", _opt(c.grasp_force_N, 3))


def _verdict_lines(rows: list[Table1Row]) -> list[str]:
    return [f"{r.object}: {r.centre_only.text()}" for r in rows if r.centre_only is not None]


def format_table(rows: list[Table1Row]) -> str:
    """Plain-text table, ours beside the paper's, then the centre-only best, counter-traction
    (error, grasp position and force) and the peak displacement of each plan."""
    head = (f"{'object':>7} | {'unplanned mm':>12} {'paper':>6} | {'planned mm':>16} "
            f"{'paper':>6} | {'reduction':>9} | {'centre best':>11} | {'c-t mm':>7} "
            f"{'grasp mm':>8} {'N':>6} | peak u mm (unpl / plan / c-t)")
    lines = [head, "-" * len(head)]
    for r in rows:
        red = "" if r.reduction_pct is None else f"{r.reduction_pct:.1f} %"
        ct, at, force = _grasp(r)
        lines.append(f"{r.object:>7} | {_with_error(r, 'unplanned', 3):>12} "
                     f"{r.paper_unplanned_mm:>6.2f} | "
                     f"{_with_error(r, 'planned', 4):>16} {r.paper_planned_mm:>6.2f} | {red:>9} | "
                     f"{_opt(r.centre_only_best_mm):>11} | {ct:>7} {at:>8} {force:>6} | "
                     f"{_loads(r, 'peak_displacement_mm', 1)}")
    notes = _range_lines(rows) + _limit_lines(rows) + _ends_lines(rows) + _verdict_lines(rows)
    return "\n".join(lines + [f"  {line}" for line in notes])


def format_markdown(rows: list[Table1Row]) -> str:
    """The Markdown table (the tissue loads of the three plans beside the errors) and the
    centre-only verdicts."""
    lines = ["| object | unplanned (mm) | paper unplanned (mm) | planned (mm) | "
             "paper planned (mm) | reduction | centre only, best (mm) | "
             "counter-traction (mm) | grasp at (mm) | grasp force (N) | "
             "peak displacement (mm) | largest stretch | peak needle force (N) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        red = "" if r.reduction_pct is None else f"{r.reduction_pct:.1f} %"
        ct, at, force = _grasp(r)
        lines.append(f"| {r.object} | {_with_error(r, 'unplanned', 3)} | "
                     f"{r.paper_unplanned_mm:.2f} | "
                     f"{_with_error(r, 'planned', 4)} | {r.paper_planned_mm:.2f} | {red} | "
                     f"{_opt(r.centre_only_best_mm)} | {ct} | {at} | {force} | "
                     f"{_loads(r, 'peak_displacement_mm', 1)} | "
                     f"{_loads(r, 'max_principal_stretch', 2)} | "
                     f"{_loads(r, 'peak_needle_force_N', 2)} |")
    verdicts = _verdict_lines(rows)
    notes = ["", "Tissue loads: unplanned / planned (aim rule) / counter-traction.", ""]
    notes += [f"- {line}" for line in _limit_lines(rows) + _ends_lines(rows)]
    if any(r.finer_mm for r in rows):
        notes += ["", "\u00b1: the difference to the same column at the next finer level; "
                  "plans made here and executed on the finer model: " + "; ".join(
                      f"{r.object} " + ", ".join(
                          f"{c} {_opt(v)} mm" for c, v in r.on_finer_mm.items())
                      for r in rows if r.on_finer_mm)]
        notes += [f"- {line}" for line in _range_lines(rows)]
    if verdicts:
        notes += ["", "Centre-only verdicts (stored; `stitchsim centre-verdict` regenerates "
                  "them):"] + [f"- {line}" for line in verdicts]
    return "\n".join(lines + notes) + "\n"
