"""The shape of the paper's Table 2: how wrong must the model be for the open-loop plan to
give the experiments' reductions (52-71 %), and what would closed loop have given there?

The paper's experiments executed the plan computed on the model on real objects whose
parameters the model only approximates. Here the "real" tissue is the scenario with its
stiffness (lambda and mu together) scaled by (1 + s), s the model error, for a list of s:
per s the unplanned error on the true tissue, the nominal open-loop plan's needle poses
executed on it, and the closed-loop servo on it, and the open-loop reduction
1 - planned / unplanned.

    stitchsim table2 [SCENARIO.toml] [--errors 0.3,0.45,0.6,0.8] [--json OUT]
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from stitchsim.config import check_number
from stitchsim.errors import ConvergenceError, InputError
from stitchsim.insertion import execute, simulate
from stitchsim.needle_path import NeedlePath
from stitchsim.planning import ClosedLoopPlanner, OpenLoopPlanner
from stitchsim.pool import map_ordered
from stitchsim.runner import perturbed
from stitchsim.scenario import Scenario

#: the paper's Table 2 (experiments): object -> (unplanned, planned) exit error, mm
PAPER_TABLE2_MM = {"10x10": (0.80, 0.35), "5x10": (1.47, 0.43), "4x10": (2.69, 1.18),
                   "3x10": (5.20, 2.47)}


@dataclass(frozen=True)
class MismatchRow:
    stiffness_error: float  # s: true lambda, mu = (1 + s) x the model's
    unplanned_mm: float | None
    open_loop_mm: float | None
    closed_loop_mm: float | None
    failure: str | None = None

    @property
    def reduction_pct(self) -> float | None:
        if self.unplanned_mm is None or self.open_loop_mm is None:
            return None
        return 100.0 * (1.0 - self.open_loop_mm / self.unplanned_mm)

    def to_dict(self) -> dict:
        return asdict(self) | {"reduction_pct": self.reduction_pct}


def _scan_job(job: tuple[Scenario, NeedlePath, float]) -> MismatchRow:
    """One stiffness error s (a pool worker): unplanned, the plan executed, closed loop."""
    nominal, path, s = job
    true = perturbed(nominal, {"lam": s, "mu": s})
    try:
        none = simulate(true).exit_error_mm
        replay = execute(path, true).exit_error_mm
        closed = simulate(true, ClosedLoopPlanner()).exit_error_mm
        return MismatchRow(s, none, replay, closed)
    except ConvergenceError as exc:
        return MismatchRow(s, None, None, None, failure=str(exc))


def mismatch_scan(nominal: Scenario, errors: list[float], log=print,
                  workers: int | None = None) -> list[MismatchRow]:
    """One row per stiffness error s (see the module docstring), the rows on ``workers``
    processes (``stitchsim.pool``)."""
    plan = simulate(nominal, OpenLoopPlanner())
    log(f"{nominal.name}: nominal open-loop plan {plan.exit_error_mm:.4f} mm")
    rows = []
    for row in map_ordered(_scan_job, [(nominal, plan.path, s) for s in errors], workers):
        rows.append(row)
        log(format_row(row))
    return rows


def format_row(row: MismatchRow) -> str:
    if row.failure:
        return f"  s = {row.stiffness_error:+.2f}: failed: {row.failure}"
    return (f"  s = {row.stiffness_error:+.2f}: unplanned {row.unplanned_mm:.3f} mm, open-loop "
            f"{row.open_loop_mm:.3f} mm ({row.reduction_pct:.0f} % reduction), closed-loop "
            f"{row.closed_loop_mm:.4f} mm")


def parse_errors(text: str) -> list[float]:
    """``"0.3,0.45"`` -> [0.3, 0.45]; InputError unless each is a finite number > -1."""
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

