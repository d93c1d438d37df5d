"""The shape of the paper's Table 2: how wrong must the model be for the open-loop plan to
give the experiments' reductions (52-71 %), and what would closed loop have given there?

The paper's experiments executed the plan computed on the model on real objects whose
parameters the model only approximates. Here the "real" tissue is the scenario with its
stiffness (lambda and mu together) scaled by (1 + s), s the model error, for a list of s:
per s the unplanned error on the true tissue, the nominal open-loop plan's needle poses
executed on it, and the closed-loop servo on it, and the open-loop reduction
1 - planned / unplanned.

    stitchsim table2 [SCENARIO.toml] [--errors 0.3,0.45,0.6,0.8] [--refine spacings]
        [--json OUT]

With ``--refine`` the scan runs again on the next finer model (``stitchsim.resolution``:
the plan made on the finer nominal model, the true tissues finer too), and each figure's
resolution error is its difference to that run (``resolution_errors``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from stitchsim.config import check_number
from stitchsim.errors import ConvergenceError, InputError, outcome_of
from stitchsim.insertion import InsertionResult, execute, simulate
from stitchsim.insertion.result import count_ends
from stitchsim.needle_path import NeedlePath
from stitchsim.planning.planners import ClosedLoopPlanner, OpenLoopPlanner
from stitchsim.planning.runner import perturbed
from stitchsim.pool import map_ordered
from stitchsim.resolution import resolution_error_mm
from stitchsim.scenario import Scenario

#: the three runs of a row, in order
STRATEGIES = ("unplanned", "open-loop", "closed-loop")
#: the paper's Table 2 (experiments): object -> (unplanned, planned) exit error, mm
PAPER_TABLE2_MM = {"10x10": (0.80, 0.35), "5x10": (1.47, 0.43), "4x10": (2.69, 1.18),
                   "3x10": (5.20, 2.47)}


@dataclass(frozen=True)
class MismatchRow:
    """One stiffness error s of the scan: the three strategies on the true tissue.

    Attributes:
        unplanned_mm: the unplanned exit error, mm (None: the run did not reach the
            surface).
        open_loop_mm: the nominal plan's exit error on the true tissue, mm (None as above).
        closed_loop_mm: the closed-loop servo's exit error, mm (None as above).
        failure: the runs that did not end in an exit, and why ("; "-joined); None if all
            did.
    """

    stiffness_error: float  # s: true lambda, mu = (1 + s) x the model's
    unplanned_mm: float | None
    open_loop_mm: float | None
    closed_loop_mm: float | None
    failure: str | None = None
    #: strategy (``STRATEGIES``) -> what ended its run (one of ``END_REASONS``)
    ends: dict[str, str] = field(default_factory=dict)

    @property
    def reduction_pct(self) -> float | None:
        """The open-loop reduction 1 - planned / unplanned, %; None without both."""
        if self.unplanned_mm is None or self.open_loop_mm is None:
            return None
        return 100.0 * (1.0 - self.open_loop_mm / self.unplanned_mm)

    def to_dict(self) -> dict:
        """The row's fields and ``reduction_pct`` as a dict."""
        return asdict(self) | {"reduction_pct": self.reduction_pct}


def _scan_job(job: tuple[Scenario, NeedlePath, float]) -> MismatchRow:
    """One stiffness error s (a pool worker): unplanned, the plan executed, closed loop;
    each run on its own, so one that fails does not take the others with it. A run's exit
    error counts only where it reached the surface (an exit or a tear)."""
    nominal, path, s = job
    true = perturbed(nominal, {"lam": s, "mu": s})
    runs: dict[str, Callable[[], InsertionResult]] = {
        "unplanned": lambda: simulate(true),
        "open-loop": lambda: execute(path, true),
        "closed-loop": lambda: simulate(true, ClosedLoopPlanner())}
    errors: dict[str, float | None] = {}
    ends: dict[str, str] = {}
    failures: list[str] = []
    for name, run in runs.items():
        try:
            result = run()
        except ConvergenceError as exc:
            errors[name], ends[name] = None, outcome_of(exc)
            failures.append(f"{name}: {exc}")
            continue
        ends[name] = result.end_reason
        reached = result.end_reason in ("exit", "tear")
        errors[name] = result.exit_error_mm if reached else None
        if result.end_reason != "exit":
            failures.append(f"{name}: {result.end_reason}: {result.end_message}")
    return MismatchRow(s, errors["unplanned"], errors["open-loop"], errors["closed-loop"],
                       failure="; ".join(failures) or None, ends=ends)


def count_row_ends(rows: list[MismatchRow]) -> dict[str, dict[str, int]]:
    """Per strategy, how many of the rows' runs ended each way (``count_ends``: exits,
    tears, left-tissue ends, exits not reached and numerical failures apart)."""
    return {name: count_ends(r.ends.get(name) for r in rows) for name in STRATEGIES}


def mismatch_scan(nominal: Scenario, errors: list[float], log=print,
                  workers: int | None = None) -> list[MismatchRow]:
    """The shape of the paper's Table 2 (see the module docstring).

    Args:
        nominal: the model the plan is made on.
        errors: stiffness errors s: the true tissue's lambda and mu are (1 + s) times the
            model's (each > -1).
        log: called with one line per finished row.
        workers: processes (``stitchsim.pool``; None: the cores).

    Returns:
        One ``MismatchRow`` per s: unplanned, open-loop and closed-loop exit errors (mm).
        A row's run that raises is recorded in the row, not raised.

    Raises:
        ConvergenceError: the open-loop plan on the nominal model failed
            (``InsertionEnded`` where it ended physically).
    """
    plan = simulate(nominal, OpenLoopPlanner())
    log(f"{nominal.name}: nominal open-loop plan {plan.exit_error_mm:.4f} mm")
    rows = []
    for row in map_ordered(_scan_job, [(nominal, plan.path, s) for s in errors], workers):
        rows.append(row)
        log(format_row(row))
    for name, ends in count_row_ends(rows).items():
        log(f"  {name}: " + ", ".join(f"{v} {k}" for k, v in ends.items()))
    return rows


def format_row(row: MismatchRow) -> str:
    """One line: s, the three exit errors (mm), the reduction and any failure."""

    def mm(value: float | None, digits: int) -> str:
        return "-" if value is None else f"{value:.{digits}f} mm"

    reduction = "" if row.reduction_pct is None else f" ({row.reduction_pct:.0f} % reduction)"
    line = (f"  s = {row.stiffness_error:+.2f}: unplanned {mm(row.unplanned_mm, 3)}, "
            f"open-loop {mm(row.open_loop_mm, 3)}{reduction}, closed-loop "
            f"{mm(row.closed_loop_mm, 4)}")
    return f"{line}; {row.failure}" if row.failure else line


def resolution_errors(rows: list[MismatchRow], finer: list[MismatchRow]
                      ) -> list[dict[str, float | None]]:
    """Per row, each strategy's |exit error - the same at the next finer level| (mm).

    Args:
        rows: the scan at the scenario's resolution.
        finer: the same scan (the same stiffness errors, in order) on the finer model.

    Returns:
        One dict per row: ``unplanned_resolution_error_mm``,
        ``open_loop_resolution_error_mm`` and ``closed_loop_resolution_error_mm`` (mm; None
        where either run gave no exit error).

    Raises:
        ValueError: the two scans are not of the same stiffness errors.
    """
    if [r.stiffness_error for r in rows] != [r.stiffness_error for r in finer]:
        raise ValueError("the finer scan is not of the same stiffness errors")
    out = []
    for here, there in zip(rows, finer, strict=True):
        errors: dict[str, float | None] = {}
        for attr in _FIGURES:
            errors[f"{attr.removesuffix('_mm')}_resolution_error_mm"] = resolution_error_mm(
                getattr(here, attr), getattr(there, attr))
        out.append(errors)
    return out


#: the ``MismatchRow`` fields of the strategies' exit errors, in ``STRATEGIES`` order
_FIGURES = ("unplanned_mm", "open_loop_mm", "closed_loop_mm")


def format_resolution_row(row: MismatchRow, errors: dict[str, float | None]) -> str:
    """One line: s and each exit error +- its resolution error (mm)."""

    def mm(attr: str, digits: int) -> str:
        value = getattr(row, attr)
        error = errors[f"{attr.removesuffix('_mm')}_resolution_error_mm"]
        if value is None:
            return "-"
        return f"{value:.{digits}f} \u00b1 {'?' if error is None else f'{error:.{digits}f}'} mm"

    return (f"  s = {row.stiffness_error:+.2f}: unplanned {mm('unplanned_mm', 3)}, "
            f"open-loop {mm('open_loop_mm', 3)}, closed-loop {mm('closed_loop_mm', 4)}")


def parse_errors(text: str) -> list[float]:
    """``"0.3,0.45"`` -> [0.3, 0.45]; InputError unless each is a finite number > -1.

    Args:
        text: comma-separated stiffness errors s (dimensionless, relative).

    Returns:
        The stiffness errors, in order.

    Raises:
        InputError: an item is not a finite number > -1, or there is none.
    """
    try:
        errors = [float(x) for x in text.split(",")]
        for e in errors:
            check_number(e, "parse_errors", "text", gt=-1)
    except (ValueError, InputError):
        errors = []
    if not errors:
        raise InputError("parse_errors", "text", "expected finite numbers > -1 separated by "
                         f"commas, got {text!r}")
    return errors

