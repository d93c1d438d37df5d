"""The whole-stitch optimiser: a smooth correction of a whole centre path (and of the
grasper's pull) that minimises the exit error, subject to the tissue staying valid.

Parametrisation. The progress along the base path (the aim rule's plan) is
phi = pose index / (poses - 1) in [0, 1] (not the cut length: on thin tissue the strip
rides with the needle and the cut lags far behind the needle's turn). The centre at every
pose is the base path's centre plus a correction delta(phi), piecewise linear between
knots phi_1 < ... < phi_K with delta(0) = 0 (the needle enters where the bite says):
2K parameters (x and y at each knot), mm. With a grasp the two components of the jaws'
pull (``grasp.pull_mm``, ramped in with the needle's turn) are two more parameters.

Method: Gauss-Newton on the signed exit error e(p) (the under-bite, mm; one residual)
with finite-difference gradients (one insertion per parameter, ``FD_STEP_MM``), the
minimum-norm step p <- p - e g / |g|^2 inside a trust region, and Broyden updates of g
after accepted steps (an insertion per iteration instead of 2K + 1). Why this method:
the residual is one smooth scalar, so one gradient gives the whole Newton step; the
insertion is a black box with a failure region (folds, the needle leaving the tissue)
that a derivative-free search would probe blindly, while a trust region backs off from
it. Sensitivities of the equilibrium (an adjoint through every step's tip search and
creep policy) would save the finite differences but not the failure handling.

Validity: every insertion must complete (reach the exit with its equilibria) and keep
det F >= min(``DET_F_FLOOR``, the base insertion's smallest det F) in every integration
cell at every step (no closer to a fold than the floor, or than the plan it improves on),
and a grasp's force must stay within ``grasp.force_limit_N``. An invalid trial (one of
those, an insertion that raised a ``ConvergenceError``, or a pull the scenario refuses, an
``InputError``) counts as a failed step: the trust region halves. Any other exception is a
defect and propagates.

The optimiser starts from the base path (p = 0) and keeps the best valid insertion, so it
is never worse than the aim rule it starts from; a start over the grasp force limit is not
valid (the search goes on from it until a valid trial meets the tolerance). Results are
never changed in place: the best is a new ``InsertionResult`` (``dataclasses.replace``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stitchsim.errors import ConvergenceError, InputError
from stitchsim.insertion import InsertionResult, PlannerContext, PlanReport, simulate
from stitchsim.needle_path import NeedlePath
from stitchsim.scenario import Scenario

#: ``OptimisationResult.stopped`` when the search ran out of insertions (still improving).
BUDGET_USED = "the budget of {} insertions is used"


def ran_out_of_budget(stopped: str) -> bool:
    """Whether a search that stopped for ``stopped`` (``OptimisationResult.stopped``) ended
    on its budget of insertions rather than on a finding."""
    prefix, suffix = BUDGET_USED.split("{}")
    return stopped.startswith(prefix) and stopped.endswith(suffix)


#: det F below this anywhere in the tissue is taken as a fold: the trial is invalid (unless
#: the base plan is already below it: then its own value is the floor). It rejects what is
#: close to inverting (a 20x compression of a cell).
DET_F_FLOOR = 0.05
#: Knots of the centre correction over the needle's progress phi (delta(0) = 0).
DEFAULT_KNOTS = (1.0 / 3.0, 2.0 / 3.0, 1.0)
#: Finite-difference step of the gradient (mm of centre offset or of pull).
FD_STEP_MM = 0.5
#: The trust region starts at this step length (mm) and the search stops below the last.
INITIAL_TRUST_MM = 4.0
MIN_TRUST_MM = 0.05
#: The exit does not respond when |de/dp| is below this (mm of exit per mm of parameter).
MIN_SENSITIVITY = 1e-3


@dataclass(frozen=True)
class CentreSchedule:
    """A planner that puts the needle centre at the base path's centre of each pose plus
    ``delta(phi)`` (piecewise linear through ``(0, 0)`` and ``(knots[k], offsets_mm[k])``).
    It solves nothing itself: each step is one equilibrium, like the unplanned insertion.

    Attributes:
        base: the base path (the aim rule's plan) whose pose centres are corrected.
        knots: phi_1 < ... < phi_K in (0, 1], the progress along the base path
            (dimensionless).
        offsets_mm: K (x, y) corrections delta(phi_k), mm.
        name: the planner's name in the result.
    """

    base: NeedlePath
    knots: tuple[float, ...]
    offsets_mm: tuple[tuple[float, float], ...]
    name: str = "optimised"
    samples_current_centre = False

    def correction(self, phi: float) -> np.ndarray:
        """delta(phi), (2,) float, mm: linear between the knots, zero at phi = 0.

        Args:
            phi: the progress along the base path, pose index / (poses - 1), in [0, 1].
        """
        xs = np.concatenate([[0.0], self.knots])
        table = np.vstack([np.zeros(2), np.asarray(self.offsets_mm, dtype=float)])
        return np.array([np.interp(phi, xs, table[:, a]) for a in range(2)])

    def start(self, scenario: Scenario) -> _ScheduleRun:
        """A run of the schedule (``scenario`` unused)."""
        return _ScheduleRun(self)


class _ScheduleRun:
    def __init__(self, planner: CentreSchedule):
        self.planner = planner

    def next_centre(self, ctx: PlannerContext) -> np.ndarray:
        base = self.planner.base
        index = base.pose_index(ctx.step, ctx.kind, ctx.creep_index)
        phi = index / max(1, len(base) - 1)
        return base.centre_mm[index] + self.planner.correction(phi)

    def report(self) -> PlanReport:
        return PlanReport(plan=self.planner.name)


@dataclass(frozen=True)
class Trial:
    """One insertion of the search: its parameters, signed exit error (mm; None: invalid)
    and why it is invalid.

    Attributes:
        parameters: (2K,) or (2K + 2,) float, mm: the knots' centre corrections (x, y per
            knot), then with a pull the change of the jaws' pull (x, y).
        underbite_mm: the signed exit error e(p), mm; None: the trial is invalid.
        invalid: why the trial is invalid; None if valid.
        result: the insertion; None where it raised.
    """

    parameters: np.ndarray
    underbite_mm: float | None
    invalid: str | None = None
    result: InsertionResult | None = None


@dataclass(frozen=True)
class OptimisationResult:
    """The best valid insertion found, how it was found and why the search stopped.

    ``sensitivity`` is d(signed exit error)/d(parameter) (mm/mm) at the start, in the
    order of ``parameter_names``: the evidence of what the centre (and pull) can do.
    ``improved``: the best is a trial of the search, not the start. ``invalid``: why the
    best is not valid (only where the start is invalid and no trial was valid).

    Attributes:
        best: the best valid insertion (the start if no trial was better), named
            "optimised" where improved, its report marked converged or not.
        parameters: (n,) float, mm, the best insertion's parameters (``Trial.parameters``).
        parameter_names: n names, "centre_x_at_0.33", ..., then "pull_x", "pull_y".
        insertions: insertions run by the search (the start not counted).
        stopped: why the search stopped, in words.
        start_error_mm: the start's exit error, mm.
        sensitivity: n values of d(signed exit error)/d(parameter) at the start, mm/mm.
        errors_mm: the exit errors of the valid insertions in order, the start's first if
            valid, mm.
        improved: see above.
        invalid: see above.
    """

    best: InsertionResult
    parameters: np.ndarray
    parameter_names: list[str]
    insertions: int
    stopped: str
    start_error_mm: float
    sensitivity: list[float]
    errors_mm: list[float] = field(default_factory=list)
    improved: bool = False
    invalid: str | None = None

    @property
    def exit_error_mm(self) -> float:
        """The best insertion's exit error, mm."""
        return self.best.exit_error_mm

    def to_dict(self) -> dict:
        """The result as JSON-ready data (parameters and sensitivities by name)."""
        names = self.parameter_names
        return {"exit_error_mm": self.exit_error_mm, "start_error_mm": self.start_error_mm,
                "insertions": self.insertions, "stopped": self.stopped,
                "parameters": dict(zip(names, self.parameters.tolist(), strict=True)),
                "sensitivity": dict(zip(names, self.sensitivity, strict=True)),
                "errors_mm": self.errors_mm, "improved": self.improved,
                "invalid": self.invalid}


def optimise_stitch(scenario: Scenario, base: InsertionResult, *, tol_mm: float = 0.05,
                    knots: tuple[float, ...] = DEFAULT_KNOTS, pull: bool = False,
                    max_insertions: int = 24, log: Callable[[str], None] | None = None
                    ) -> OptimisationResult:
    """Minimise |exit error| over the centre correction (and, with ``pull`` and a
    ``scenario.grasp``, its pull) from ``base`` (the aim rule's insertion on
    ``scenario``: p = 0). See the module docstring. Deterministic.

    Args:
        scenario: the stitch (with a ``[grasp]`` where ``pull``).
        base: the aim rule's insertion on ``scenario``, the start.
        tol_mm: stop once the best valid insertion's |exit error| is at most this, mm.
        knots: phi_1 < ... < phi_K of the centre correction, in (0, 1].
        pull: also optimise the jaws' pull (x and y).
        max_insertions: the budget of insertions.
        log: called with one line per insertion.

    Returns:
        The ``OptimisationResult``. Trials that raise ``ConvergenceError`` or
        ``InputError`` count as invalid steps, not exceptions.

    Raises:
        ValueError: ``pull`` without a ``scenario.grasp``.
    """
    if pull and scenario.grasp is None:
        raise ValueError("pull=True needs a scenario with a [grasp]")
    names = [f"centre_{a}_at_{phi:.2f}" for phi in knots for a in "xy"]
    if pull:
        names += ["pull_x", "pull_y"]
    n = len(names)
    pull0 = np.asarray(scenario.grasp.pull_mm, dtype=float) if pull else np.zeros(2)
    count = 0
    errors: list[float] = []
    floor = min(DET_F_FLOOR, base.tissue_load.min_jacobian)

    def check(r: InsertionResult, sc: Scenario) -> str | None:
        """Why the insertion ``r`` on ``sc`` is not valid, or None."""
        if r.tissue_load.min_jacobian < floor:
            return f"det F = {r.tissue_load.min_jacobian:.3g} < {floor:.3g}"
        if sc.grasp is not None and r.tissue_load.peak_grasp_force_N > sc.grasp.force_limit_N:
            return (f"grasp force {r.tissue_load.peak_grasp_force_N:.3g} N over the force "
                    f"limit {sc.grasp.force_limit_N} N")
        return None

    def run(p: np.ndarray) -> Trial:
        nonlocal count
        count += 1
        planner = CentreSchedule(base.path, tuple(knots),
                                 tuple(map(tuple, p[:2 * len(knots)].reshape(-1, 2))))
        sc = scenario
        try:
            if pull:
                sc = scenario.with_values(**{"grasp.pull_mm": tuple(pull0 + p[-2:])})
            r = simulate(sc, planner)
        except (ConvergenceError, InputError) as exc:  # a trial the tissue cannot take
            return Trial(p, None, str(exc).splitlines()[0])
        invalid = check(r, sc)
        if invalid is None:
            errors.append(r.exit_error_mm)
        if log:
            state = f"exit error {r.exit_error_mm:.4f} mm" + (f" ({invalid})" if invalid else "")
            log(f"  insertion {count}: {state}")
        return Trial(p, None if invalid else r.underbite_mm, invalid, r)

    p = np.zeros(n)
    start_invalid = check(base, scenario)
    # the start's error drives the first step even where the start is not valid
    current = Trial(p, base.underbite_mm, start_invalid, base)
    best: Trial | None = current if start_invalid is None else None
    if start_invalid is None:
        errors.append(base.exit_error_mm)

    def better(t: Trial) -> bool:
        return t.underbite_mm is not None and (best is None or abs(t.underbite_mm) < abs(
            best.underbite_mm))
    start_error = base.exit_error_mm
    sensitivity: list[float] = []
    stopped = ""
    trust = INITIAL_TRUST_MM
    gradient: np.ndarray | None = None
    fresh = False  # the gradient is a finite difference at the current point
    while True:
        if best is not None and abs(best.underbite_mm) <= tol_mm:
            stopped = f"the exit error is within the tolerance {tol_mm} mm"
            break
        if count >= max_insertions:
            stopped = BUDGET_USED.format(max_insertions)
            break
        if gradient is None:  # finite differences about the current point
            gradient = np.zeros(n)
            for k in range(n):
                if count >= max_insertions:
                    break
                probe = current.parameters.copy()
                probe[k] += FD_STEP_MM
                t = run(probe)
                if t.underbite_mm is None:
                    probe[k] -= 2 * FD_STEP_MM  # the other side
                    t = run(probe)
                    if t.underbite_mm is None:
                        continue  # both sides invalid: no information on this parameter
                    gradient[k] = (current.underbite_mm - t.underbite_mm) / FD_STEP_MM
                else:
                    gradient[k] = (t.underbite_mm - current.underbite_mm) / FD_STEP_MM
                if better(t):
                    best = t
            fresh = True
            if not sensitivity:
                sensitivity = gradient.tolist()
            if count >= max_insertions:
                continue
        g2 = float(gradient @ gradient)
        if math.sqrt(g2) < MIN_SENSITIVITY:
            stopped = (f"the exit does not respond to the parameters (|de/dp| = "
                       f"{math.sqrt(g2):.2g} mm/mm)")
            break
        step = -current.underbite_mm * gradient / g2
        length = float(np.linalg.norm(step))
        if length > trust:
            step *= trust / length
        trial = run(current.parameters + step)
        if trial.underbite_mm is not None and (current.invalid is not None or abs(
                trial.underbite_mm) < abs(current.underbite_mm)):
            # Broyden update of the gradient along the step
            gradient = gradient + (trial.underbite_mm - current.underbite_mm
                                   - gradient @ step) * step / float(step @ step)
            current = trial
            fresh = False
            if better(trial):
                best = trial
            trust = min(2 * trust, 4 * INITIAL_TRUST_MM)
        else:
            trust = 0.5 * min(trust, length)
            if trust < MIN_TRUST_MM:
                why = trial.invalid or "the error grows"
                stopped = (f"no step longer than {MIN_TRUST_MM} mm reduces the error "
                           f"(last trial: {why})")
                break
            if not fresh:
                gradient = None  # a Broyden estimate that failed: differences again
    chosen = best if best is not None else Trial(p, base.underbite_mm, start_invalid, base)
    result = chosen.result
    assert result is not None
    improved = best is not None and result is not base
    plan = "optimised" if improved else result.plan
    invalid = None if best is not None else f"{start_invalid}, and no valid trial"
    converged = invalid is None and abs(chosen.underbite_mm) <= tol_mm
    report = result.report or PlanReport(plan=plan)
    result = dataclasses.replace(result, plan=plan, report=dataclasses.replace(
        report, plan=plan, converged=converged, tol_mm=tol_mm, error_mm=result.exit_error_mm))
    return OptimisationResult(result, chosen.parameters, names, count, stopped, start_error,
                              sensitivity or [0.0] * n, errors, improved, invalid)
