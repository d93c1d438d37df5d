"""The paper's Table 1 reproduced: unplanned vs planned (open-loop) exit error, four objects,
and what the product adds: the best that centre motion alone reaches (the stored verdict,
``stitchsim.verdict``) and the plan with counter-traction (``plan_stitch``: the least
invasive grasp candidate that meets the tolerance), each with what it does to the tissue
(``TissueLoad``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from stitchsim.errors import ConvergenceError, outcome_of
from stitchsim.insertion import InsertionResult
from stitchsim.insertion.result import count_ends, over_force_limit
from stitchsim.plan_stitch import (
    GRASP_CLEARANCES_MM,
    Outcome,
    best_outcome,
    grasp_candidates,
    grasp_outcome,
    least_invasive,
)
from stitchsim.pool import map_ordered
from stitchsim.runner import run_plan
from stitchsim.scenario import GraspSpec, Scenario, load_scenario
from stitchsim.verdict import CentreVerdict

#: Table 1 of Heydari Khabbaz & Patriciu (2011): (unplanned, planned) exit error, mm.
PAPER_TABLE1_MM = {
    "10x10": (1.89, 0.01),
    "5x10": (3.00, 0.05),
    "4x10": (3.58, 0.02),
    "3x10": (4.35, 0.01),
}
SCENARIO_FILES = {key: f"block_{key}.toml" for key in PAPER_TABLE1_MM}
#: The counter-traction candidates of Table 1: the two nearest of ``plan-stitch``'s (1, 3
#: and 6 mm outside the exit), so that the main job stays within its 5 minutes.
TABLE1_GRASP_GAPS_MM = GRASP_CLEARANCES_MM[:2]


@dataclass
class Table1Row:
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
        return None if self.centre_only is None else self.centre_only.best_mm

    @property
    def countertraction_mm(self) -> float | None:
        c = self.countertraction
        return None if c is None else c.exit_error_mm

    @property
    def reduction_pct(self) -> float | None:
        if self.unplanned_mm is None or self.planned_mm is None or self.unplanned_mm == 0:
            return None
        return 100.0 * (1.0 - self.planned_mm / self.unplanned_mm)

    def to_dict(self) -> dict:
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
        if self.failure:
            out["failure"] = self.failure
        return out


def paper_scenarios(folder: str | Path = "scenarios") -> dict[str, Scenario]:
    folder = Path(folder)
    return {key: load_scenario(folder / name) for key, name in SCENARIO_FILES.items()}


Job = tuple[str, Scenario, str, GraspSpec | None]


def _run_job(job: Job) -> tuple[InsertionResult | Outcome | None, str, str | None]:
    """One Table 1 insertion (a pool worker): (result, "", None) or (None, why it failed,
    what ended it); a counter-traction candidate gives its ``Outcome``."""
    key, scenario, plan, grasp = job
    if grasp is not None:
        return grasp_outcome(scenario, grasp), "", None
    try:
        return run_plan(scenario, plan), "", None
    except ConvergenceError as exc:
        return None, f"{plan}: {exc}", outcome_of(exc)


def table1(scenarios: dict[str, Scenario], workers: int | None = None,
           progress: Callable[[int, int, str], None] | None = None,
           verdicts: dict[str, CentreVerdict] | None = None,
           countertraction: bool = True) -> list[Table1Row]:
    """Run unplanned and open-loop planned insertions of each object and (with
    ``countertraction``) each grasp candidate of ``plan_stitch.grasp_candidates``, on
    ``workers`` processes (``stitchsim.pool``; default: the cores), the longest first.
    ``verdicts``: the stored centre-only verdicts by object.

    ``progress(done, total, message)`` after each run. A run that does not converge becomes
    a row with ``failure`` set (and None for its error), not an exception.
    """
    # the longest first, so that no worker idles at the end: the open-loop plans (4x10's
    # takes 40 s, its aim tries centres to the last step), the grasp candidates (11-17 s),
    # the unplanned runs (4-7 s). On 2 workers 103 s, the job times' sum over 2 (it was
    # 133 s with the plans after the grasps: 4x10's plan ran alone at the end)
    jobs: list[Job] = [(key, scenario, "open-loop", None) for key, scenario in scenarios.items()]
    if countertraction:
        jobs += [(key, scenario, "grasp", spec) for key, scenario in scenarios.items()
                 for spec in grasp_candidates(scenario, gaps_mm=TABLE1_GRASP_GAPS_MM)]
    jobs += [(key, scenario, "none", None) for key, scenario in scenarios.items()]
    results: dict[tuple[str, str], tuple[InsertionResult | None, str, str | None]] = {}
    grasped: dict[str, list[Outcome]] = {key: [] for key in scenarios}
    for job, outcome in zip(jobs, map_ordered(_run_job, jobs, workers, progress), strict=True):
        if job[3] is not None:
            grasped[job[0]].append(outcome[0])
        else:
            results[job[0], job[2]] = outcome
    rows = []
    for key in scenarios:
        paper_u, paper_p = PAPER_TABLE1_MM[key]
        (u, fail_u, end_u), (p, fail_p, end_p) = (results[key, "none"],
                                                  results[key, "open-loop"])
        failure = "; ".join(f for f in (fail_u, fail_p) if f)
        rows.append(Table1Row(key, u.exit_error_mm if u else None,
                              p.exit_error_mm if p else None, paper_u, paper_p, failure, u, p,
                              (verdicts or {}).get(key),
                              (least_invasive(grasped[key]) or best_outcome(grasped[key]))
                              if grasped[key] else None, end_u, end_p))
    return rows


def count_table_ends(rows: list[Table1Row]) -> dict[str, dict[str, int]]:
    """Per column (unplanned, planned, counter-traction), how the rows' insertions ended
    (``count_ends``: exits, tears, left-tissue ends, exits not reached and numerical
    failures apart)."""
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
    return (_opt(c.exit_error_mm) if c.exit_error_mm is not None else "failed",
            f"{c.grasp.position_mm:.2f}", _opt(c.grasp_force_N, 3))


def _verdict_lines(rows: list[Table1Row]) -> list[str]:
    return [f"{r.object}: {r.centre_only.text()}" for r in rows if r.centre_only is not None]


def format_table(rows: list[Table1Row]) -> str:
    """Plain-text table, ours beside the paper's, then the centre-only best, counter-traction
    (error, grasp position and force) and the peak displacement of each plan."""
    head = (f"{'object':>7} | {'unplanned mm':>12} {'paper':>6} | {'planned mm':>10} "
            f"{'paper':>6} | {'reduction':>9} | {'centre best':>11} | {'c-t mm':>7} "
            f"{'grasp mm':>8} {'N':>6} | peak u mm (unpl / plan / c-t)")
    lines = [head, "-" * len(head)]
    for r in rows:
        red = "" if r.reduction_pct is None else f"{r.reduction_pct:.1f} %"
        ct, at, force = _grasp(r)
        lines.append(f"{r.object:>7} | {_fmt(r.unplanned_mm):>12} {r.paper_unplanned_mm:>6.2f} | "
                     f"{_fmt(r.planned_mm, 4):>10} {r.paper_planned_mm:>6.2f} | {red:>9} | "
                     f"{_opt(r.centre_only_best_mm):>11} | {ct:>7} {at:>8} {force:>6} | "
                     f"{_loads(r, 'peak_displacement_mm', 1)}")
    notes = _limit_lines(rows) + _ends_lines(rows) + _verdict_lines(rows)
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
        lines.append(f"| {r.object} | {_fmt(r.unplanned_mm)} | {r.paper_unplanned_mm:.2f} | "
                     f"{_fmt(r.planned_mm, 4)} | {r.paper_planned_mm:.2f} | {red} | "
                     f"{_opt(r.centre_only_best_mm)} | {ct} | {at} | {force} | "
                     f"{_loads(r, 'peak_displacement_mm', 1)} | "
                     f"{_loads(r, 'max_principal_stretch', 2)} | "
                     f"{_loads(r, 'peak_needle_force_N', 2)} |")
    verdicts = _verdict_lines(rows)
    notes = ["", "Tissue loads: unplanned / planned (aim rule) / counter-traction.", ""]
    notes += [f"- {line}" for line in _limit_lines(rows) + _ends_lines(rows)]
    if verdicts:
        notes += ["", "Centre-only verdicts (stored; `stitchsim centre-verdict` regenerates "
                  "them):"] + [f"- {line}" for line in verdicts]
    return "\n".join(lines + notes) + "\n"
