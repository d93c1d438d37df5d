"""The paper's Table 1 reproduced: unplanned vs planned (open-loop) exit error, four objects."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from stitchsim.errors import ConvergenceError
from stitchsim.insertion import InsertionResult
from stitchsim.pool import map_ordered
from stitchsim.runner import run_plan
from stitchsim.scenario import Scenario, load_scenario

#: Table 1 of Heydari Khabbaz & Patriciu (2011): (unplanned, planned) exit error, mm.
PAPER_TABLE1_MM = {
    "10x10": (1.89, 0.01),
    "5x10": (3.00, 0.05),
    "4x10": (3.58, 0.02),
    "3x10": (4.35, 0.01),
}
SCENARIO_FILES = {key: f"block_{key}.toml" for key in PAPER_TABLE1_MM}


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
        }
        if self.failure:
            out["failure"] = self.failure
        return out


def paper_scenarios(folder: str | Path = "scenarios") -> dict[str, Scenario]:
    folder = Path(folder)
    return {key: load_scenario(folder / name) for key, name in SCENARIO_FILES.items()}


def _run_job(job: tuple[str, Scenario, str]) -> tuple[InsertionResult | None, str]:
    """One Table 1 insertion (a pool worker): (result, "") or (None, why it failed)."""
    key, scenario, plan = job
    try:
        return run_plan(scenario, plan), ""
    except ConvergenceError as exc:
        return None, f"{plan}: {exc}"


def table1(scenarios: dict[str, Scenario], workers: int | None = None,
           progress: Callable[[int, int, str], None] | None = None) -> list[Table1Row]:
    """Run unplanned and open-loop planned insertions of each object, on ``workers``
    processes (``stitchsim.pool``; default: the cores), planned runs (the longest) first.

    ``progress(done, total, message)`` after each run. A run that does not converge becomes
    a row with ``failure`` set (and None for its error), not an exception.
    """
    jobs = [(key, scenario, plan) for plan in ("open-loop", "none")
            for key, scenario in scenarios.items()]
    results: dict[tuple[str, str], tuple[InsertionResult | None, str]] = {}
    for job, outcome in zip(jobs, map_ordered(_run_job, jobs, workers, progress), strict=True):
        results[job[0], job[2]] = outcome
    rows = []
    for key in scenarios:
        paper_u, paper_p = PAPER_TABLE1_MM[key]
        (u, fail_u), (p, fail_p) = results[key, "none"], results[key, "open-loop"]
        failure = "; ".join(f for f in (fail_u, fail_p) if f)
        rows.append(Table1Row(key, u.exit_error_mm if u else None,
                              p.exit_error_mm if p else None, paper_u, paper_p, failure, u, p))
    return rows


def _fmt(value: float | None, digits: int = 3) -> str:
    return "failed" if value is None else f"{value:.{digits}f}"


def format_table(rows: list[Table1Row]) -> str:
    """Plain-text table, ours beside the paper's."""
    head = (f"{'object':>7} | {'unplanned mm':>12} {'paper':>6} | {'planned mm':>10} "
            f"{'paper':>6} | {'reduction':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        red = "" if r.reduction_pct is None else f"{r.reduction_pct:.1f} %"
        lines.append(f"{r.object:>7} | {_fmt(r.unplanned_mm):>12} {r.paper_unplanned_mm:>6.2f} | "
                     f"{_fmt(r.planned_mm, 4):>10} {r.paper_planned_mm:>6.2f} | {red:>9}")
    return "\n".join(lines)


def format_markdown(rows: list[Table1Row]) -> str:
    lines = ["| object | unplanned (mm) | paper unplanned (mm) | planned (mm) | "
             "paper planned (mm) | reduction |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        red = "" if r.reduction_pct is None else f"{r.reduction_pct:.1f} %"
        lines.append(f"| {r.object} | {_fmt(r.unplanned_mm)} | {r.paper_unplanned_mm:.2f} | "
                     f"{_fmt(r.planned_mm, 4)} | {r.paper_planned_mm:.2f} | {red} |")
    return "\n".join(lines) + "\n"
