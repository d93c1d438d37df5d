"""The user's question: where must the robot move the needle, and is a second instrument
needed? (``stitchsim plan-stitch``)

Strategies are tried from the least invasive on, and the first that meets the
tolerance is chosen:

1. **centre only, aim rule**: Algorithm 2 as the open-loop aim rule (``planning``);
2. **centre only, optimised**: the whole-stitch optimiser from that plan
   (``stitch_optimiser``);
3. **counter-traction**: forceps hold the top surface just outside the exit
   (``GRASP_CLEARANCES_MM`` from the desired exit point, jaws ``DEFAULT_JAW_WIDTH_MM``
   wide), the centre path planned with the grasp by the aim rule. Every candidate
   position is run; among those that meet the tolerance within the grasp force limit the
   one with the smallest peak grasp force is chosen (ties within ``FORCE_TIE_N``: the
   smaller largest principal stretch), i.e. the plan that loads the tissue least. If
   none meets it, the optimiser corrects the best candidate's centre path and pull.

A plan that meets the tolerance is then executed on the next finer model
(``RESOLUTION_CHECK``: the needle's path refined, at the plan's own step) and counts as met
only if it meets the tolerance there too: a plan must not depend on the resolution it was
made at. A centre-only aim plan that meets it here but not there is made again on the finer
model and executed on the model finer again (its resolution chosen by its error). Among the
grasp candidates the least invasive one that holds on the finer model is chosen; if none
holds, the least invasive at the scenario's resolution, and the plan says it is not met.

Every outcome says what it does to the tissue (``TissueLoad``: peak displacement,
largest principal stretch, smallest det F, peak needle and grasp forces).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from stitchsim.errors import ConvergenceError, InputError, InsertionEnded, outcome_of
from stitchsim.insertion import InsertionResult, execute, simulate
from stitchsim.insertion.result import over_force_limit
from stitchsim.planning.names import STITCH_TOL_MM as DEFAULT_TOL_MM  # exit-error tolerance, mm
from stitchsim.planning.planners import OpenLoopPlanner
from stitchsim.planning.stitch_optimiser import OptimisationResult, optimise_stitch
from stitchsim.resolution import check_refinement, refined, same_step
from stitchsim.scenario import DEFAULT_JAW_WIDTH_MM, GRASP_BITE_CLEARANCE_MM, GraspSpec, Scenario

#: Gaps (mm) between the desired exit point and the jaws' near edge, candidates in order.
GRASP_CLEARANCES_MM = (1.0, 3.0, 6.0)
#: Two grasp forces closer than this (N) count as equal (the tissue load decides).
FORCE_TIE_N = 0.05
#: The refinement (``resolution.REFINEMENTS``) of the model a plan is checked on: the
#: track zones, whose halving moves the paper scenarios' exits most (docs/convergence.md).
RESOLUTION_CHECK = "track"

Log = Callable[[str], None]


@dataclass
class Outcome:
    """One strategy tried: what it reached and at what cost.

    Attributes:
        strategy: the strategy's name in words ("centre only, aim rule", "grasp at ...").
        exit_error_mm: the insertion's exit error, mm; None: the strategy failed
            (``note`` says why).
        insertions: insertions the strategy ran.
        meets_tolerance: the exit error is within the tolerance (and, with a grasp, the
            peak grasp force within its limit).
        grasp: the counter-traction grasp; None: centre motion only.
        grasp_force_N: the peak grasp force (magnitude, whole object), N; None without a
            grasp.
        note: why it failed, or what limits it (over the force limit, why the optimiser
            stopped); "" if nothing.
        result: the insertion; None if the strategy failed.
        optimisation: the whole-stitch optimiser's result; None if it was not run.
    """

    strategy: str
    exit_error_mm: float | None  # None: the strategy failed (``note`` says why)
    insertions: int
    meets_tolerance: bool
    grasp: GraspSpec | None = None
    grasp_force_N: float | None = None
    note: str = ""
    result: InsertionResult | None = None
    optimisation: OptimisationResult | None = None
    #: what ended the insertion (one of ``END_REASONS``; a failed strategy: the physical end
    #: or numerical failure that raised; "" where no insertion was run)
    end_reason: str = ""
    #: the plan executed on the finer model (``check_on_finer``), mm; None: not executed
    #: there (not checked, or the run failed: ``finer_note``)
    on_finer_mm: float | None = None
    #: whether it meets the tolerance on the finer model too; None: not checked
    holds_on_finer: bool | None = None
    #: why the check on the finer model has no exit error ("" if it has one or was not run)
    finer_note: str = ""

    @property
    def acceptable(self) -> bool:
        """It meets the tolerance, and on the finer model too where that was checked."""
        return self.meets_tolerance and self.holds_on_finer is not False

    @property
    def end(self) -> str | None:
        """What ended the outcome's insertion (``END_REASONS``), None if none ran."""
        if self.result is not None:
            return self.result.end_reason
        return self.end_reason or None

    def to_dict(self) -> dict[str, Any]:
        """The outcome as JSON-ready data (lengths mm, forces N), with its tissue load
        and, if run, the optimiser's result."""
        out: dict[str, Any] = {
            "strategy": self.strategy, "exit_error_mm": self.exit_error_mm,
            "insertions": self.insertions, "meets_tolerance": self.meets_tolerance,
            "grasp_position_mm": None if self.grasp is None else self.grasp.position_mm,
            "grasp_force_N": self.grasp_force_N, "note": self.note,
            "end_reason": self.end, "on_finer_mm": self.on_finer_mm,
            "holds_on_finer": self.holds_on_finer, "finer_note": self.finer_note,
            "tissue_load": None if self.result is None or self.result.tissue_load is None
            else self.result.tissue_load.to_dict()}
        if self.optimisation is not None:
            out["optimisation"] = self.optimisation.to_dict()
        return out

    def line(self) -> str:
        """One line for the terminal."""
        if self.exit_error_mm is None:
            return f"{self.strategy}: failed ({self.note})"
        text = f"{self.strategy}: exit error {self.exit_error_mm:.4f} mm"
        if self.grasp_force_N is not None:
            text += f", grasp force {self.grasp_force_N:.3f} N"
        text += f", {self.insertions} insertion{'s' if self.insertions != 1 else ''}"
        if self.on_finer_mm is not None:
            text += f"; on the finer model {self.on_finer_mm:.4f} mm"
        elif self.finer_note:
            text += f"; on the finer model: {self.finer_note}"
        if self.note:
            text += f" ({self.note})"
        return text


@dataclass
class StitchPlan:
    """The chosen plan (``result``: its insertion, ``result.path`` the needle and grasp
    poses) and every strategy tried.

    Attributes:
        scenario: the stitch planned.
        tol_mm: the exit error to reach, mm.
        chosen: the chosen outcome (the first that met the tolerance, else the best).
        tried: every outcome tried, in order.
    """

    scenario: Scenario
    tol_mm: float
    chosen: Outcome
    tried: list[Outcome] = field(default_factory=list)
    #: why the search stopped short of the grasp strategies ("" if it did not)
    remark: str = ""
    #: the refinement the plans were checked on (``RESOLUTION_CHECK``); None: not checked
    check: str | None = None

    @property
    def met(self) -> bool:
        """True if the chosen outcome meets the tolerance (on the finer model too, where
        checked)."""
        return self.chosen.acceptable

    @property
    def insertions(self) -> int:
        """Insertions run over all strategies tried."""
        return sum(o.insertions for o in self.tried)

    @property
    def centre_only_best_mm(self) -> float | None:
        """The smallest exit error of the centre-only outcomes, mm (None: none ran)."""
        errors = [o.exit_error_mm for o in self.tried
                  if o.grasp is None and o.exit_error_mm is not None]
        return min(errors) if errors else None

    @property
    def reason(self) -> str:
        """Why the chosen outcome was chosen, in words."""
        if self.met:
            return f"{self.chosen.strategy} meets {self.tol_mm} mm"
        c = self.chosen
        remark = f"; {self.remark}" if self.remark else ""
        if c.meets_tolerance:  # but not on the finer model
            there = (f"{c.on_finer_mm:.4f} mm" if c.on_finer_mm is not None
                     else f"failed: {c.finer_note}")
            return (f"{c.strategy} meets {self.tol_mm} mm ({c.exit_error_mm:.4f} mm) at the "
                    f"scenario's resolution but not on the finer model ({self.check} "
                    f"refined): {there}; no strategy tried holds there{remark}")
        if c.exit_error_mm is None:
            return f"no strategy tried meets {self.tol_mm} mm; all failed ({c.note}){remark}"
        limit = over_force_limit(c.grasp, c.grasp_force_N)
        return (f"no strategy tried meets {self.tol_mm} mm; the best is "
                f"{c.strategy} with {c.exit_error_mm:.4f} mm"
                + (f", but its {limit}" if limit else "") + remark)

    @property
    def all_failed(self) -> bool:
        """True if no strategy tried gave an insertion (every one failed)."""
        return self.chosen.result is None

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``plan-stitch``: the chosen strategy, its error, grasp and plan
        (needle and grasp poses per step), every strategy tried, the tissue load."""
        c = self.chosen
        r = c.result
        assert r is not None
        grasp = None
        if c.grasp is not None:
            grasp = {"position_mm": c.grasp.position_mm, "width_mm": c.grasp.width_mm,
                     "pull_mm": list(c.grasp.pull_mm), "force_N": c.grasp_force_N,
                     "force_limit_N": c.grasp.force_limit_N}
        return {"scenario": self.scenario.name, "scenario_file": self.scenario.source,
                "strategy": c.strategy, "exit_error_mm": c.exit_error_mm,
                "tol_mm": self.tol_mm, "met": self.met, "reason": self.reason,
                "check": self.check, "on_finer_mm": c.on_finer_mm,
                "holds_on_finer": c.holds_on_finer,
                "insertions": self.insertions,
                "centre_only_best_mm": self.centre_only_best_mm, "grasp": grasp,
                "plan": r.path.to_dict(),
                "tissue_load": None if r.tissue_load is None else r.tissue_load.to_dict(),
                "tried": [o.to_dict() for o in self.tried]}


def grasp_candidates(scenario: Scenario, width_mm: float = DEFAULT_JAW_WIDTH_MM,
                     gaps_mm: tuple[float, ...] = GRASP_CLEARANCES_MM) -> list[GraspSpec]:
    """Hold-in-place grasps just outside the desired exit point, ``gaps_mm`` from it,
    nearest first (those whose jaws fit on the top edge).

    Args:
        scenario: the stitch; its desired exit point and turn sign place the candidates.
        width_mm: the jaws' width, mm.
        gaps_mm: the gaps between the desired exit point and the jaws' near edge, mm
            (each at least ``GRASP_BITE_CLEARANCE_MM``).

    Returns:
        One ``GraspSpec`` per gap whose jaws lie within the top edge, in the order of
        ``gaps_mm``; positions (the jaws' centre, x on the top edge) in mm.
    """
    exit_x = scenario.desired_exit_mm[0]
    outward = scenario.bite.turn_sign  # the exit lies at centre + turn_sign * R
    out = []
    for gap in gaps_mm:
        position = exit_x + outward * (max(gap, GRASP_BITE_CLEARANCE_MM) + width_mm / 2)
        if width_mm / 2 <= position <= scenario.tissue.width_mm - width_mm / 2:
            out.append(GraspSpec(position_mm=round(position, 6), width_mm=width_mm))
    return out


def _grasp_force(r: InsertionResult) -> float:
    return 0.0 if r.tissue_load is None else r.tissue_load.peak_grasp_force_N


def _aim(scenario: Scenario, strategy: str, tol_mm: float, grasp: GraspSpec | None
         ) -> Outcome:
    try:
        r = simulate(scenario, OpenLoopPlanner())
    except (ConvergenceError, InsertionEnded) as exc:
        return Outcome(strategy, None, 1, False, grasp, note=str(exc).splitlines()[0],
                       end_reason=outcome_of(exc))
    force = None if grasp is None else _grasp_force(r)
    note = over_force_limit(grasp, force) or ""
    return Outcome(strategy, r.exit_error_mm, 1, r.exit_error_mm <= tol_mm and not note,
                   grasp, force, note, r)



def _aim_on_finer(scenario: Scenario, tol_mm: float, check: str, say: Log
                  ) -> Outcome | None:
    """The aim rule on ``scenario`` refined once by ``check``, executed on it refined twice
    where it meets ``tol_mm``; None where that model is not a valid scenario."""
    try:
        fine = refined(scenario, 1, same_step(check))
    except InputError as exc:
        say(f"  no finer model to plan on: {exc}")
        return None
    say(f"centre only, aim rule on the finer model ({check} refined) ...")
    outcome = _aim(fine, f"centre only, aim rule on the finer model ({check} refined)",
                   tol_mm, None)
    if not outcome.meets_tolerance:
        return outcome
    say(f"  checking it on the model finer again ({check} refined twice) ...")
    return check_on_finer(fine, outcome, tol_mm, check)


def _optimised(scenario: Scenario, base: Outcome, strategy: str, tol_mm: float,
               max_insertions: int, pull: bool, log: Log | None) -> Outcome:
    assert base.result is not None
    opt = optimise_stitch(scenario, base.result, tol_mm=tol_mm, pull=pull,
                          max_insertions=max_insertions, log=log)
    r = opt.best
    grasp = base.grasp
    if pull and grasp is not None:
        grasp = dataclasses.replace(grasp, pull_mm=tuple(
            float(v) for v in (opt.parameters[-2:] + grasp.pull_mm)))
    force = None if grasp is None else _grasp_force(r)
    limit = over_force_limit(grasp, force)
    note = "; ".join(n for n in (limit, opt.stopped) if n)
    if not opt.improved:
        # the start stays the plan: it is not labelled optimised
        strategy = (f"{base.strategy} (the optimiser found no better valid plan in "
                    f"{opt.insertions} insertions)")
    return Outcome(strategy, r.exit_error_mm, opt.insertions,
                   r.exit_error_mm <= tol_mm and limit is None and opt.invalid is None,
                   grasp, force, note, r, opt)


def plan_stitch(scenario: Scenario, *, tol_mm: float = DEFAULT_TOL_MM, grasp: bool = True,
                centre_insertions: int = 20, grasp_insertions: int = 16,
                check: str | None = RESOLUTION_CHECK, log: Log | None = None) -> StitchPlan:
    """Try the strategies of the module docstring in order; the first that meets
    ``tol_mm``, on the finer model too, is chosen, else the best one.

    Args:
        scenario: the stitch to plan. With its own ``[grasp]`` it is planned with that
            grasp only (no candidate search).
        tol_mm: the exit error to reach (mm).
        grasp: False: centre motion only, no second instrument.
        centre_insertions: the whole-stitch optimiser's budget of insertions.
        grasp_insertions: the budget per grasp candidate.
        check: the refinement (``resolution.REFINEMENTS``) of the finer model a plan that
            meets ``tol_mm`` is executed on (``check_on_finer``); None: no check.
        log: called with one line per strategy tried.

    Returns:
        The ``StitchPlan``: every outcome tried and the chosen one (``chosen``) with its
        needle and grasp poses per step. A strategy whose insertion does not converge or
        ends early is an outcome with no exit error, not an exception.

    Raises:
        InputError: ``check`` is not a refinement name.
    """
    say = log or (lambda _: None)
    tried: list[Outcome] = []
    if check is not None:
        check_refinement(check, "plan_stitch")  # before any work

    def done(chosen: Outcome) -> StitchPlan:
        return StitchPlan(scenario, tol_mm, chosen, tried, check=check)

    def checked(outcome: Outcome) -> Outcome:
        """The outcome, executed on the finer model if it meets the tolerance here."""
        if check is None or not outcome.meets_tolerance:
            return outcome
        say(f"  checking it on the finer model ({check} refined) ...")
        return check_on_finer(scenario, outcome, tol_mm, check)

    centre_scenario = dataclasses.replace(scenario, grasp=None)
    if scenario.grasp is None or not grasp:
        say("centre only, aim rule ...")
        aim = checked(_aim(centre_scenario, "centre only, aim rule", tol_mm, None))
        tried.append(aim)
        say("  " + aim.line())
        if aim.acceptable:
            return done(aim)
        if aim.meets_tolerance and aim.holds_on_finer is False:
            # the plan is as good as the model it was made on: make it on the finer one
            assert check is not None
            aim_fine = _aim_on_finer(centre_scenario, tol_mm, check, say)
            if aim_fine is not None:
                tried.append(aim_fine)
                say("  " + aim_fine.line())
                if aim_fine.acceptable:
                    return done(aim_fine)
        elif aim.result is not None and centre_insertions > 0:
            # (an aim plan that meets the tolerance here leaves the optimiser nothing to do)
            say("centre only, whole-stitch optimiser ...")
            opt = checked(_optimised(centre_scenario, aim, "centre only, optimised", tol_mm,
                                     centre_insertions, False, log))
            tried.append(opt)
            say("  " + opt.line())
            if opt.acceptable:
                return done(opt)
        if not grasp:
            return done(best_outcome(tried))
    candidates = [scenario.grasp] if scenario.grasp is not None else grasp_candidates(scenario)
    if not candidates:
        remark = (f"no grasp candidate fits: {DEFAULT_JAW_WIDTH_MM:g} mm jaws "
                  f"{', '.join(f'{g:g}' for g in GRASP_CLEARANCES_MM)} mm beside the exit "
                  f"point (x = {scenario.desired_exit_mm[0]:.2f} mm) lie off the top edge")
        say(remark)
        return StitchPlan(scenario, tol_mm, best_outcome(tried), tried, remark, check=check)
    grasped: list[Outcome] = []
    for spec in candidates:
        say(f"grasp at {spec.position_mm:.2f} mm, {_motion(spec)}, aim rule ...")
        o = grasp_outcome(scenario, spec, tol_mm)
        tried.append(o)
        grasped.append(o)
        say("  " + o.line())
    meeting = by_invasiveness(grasped)
    for rank, o in enumerate(meeting):  # the least invasive first, until one holds there
        c = checked(o)
        meeting[rank] = tried[next(i for i, t in enumerate(tried) if t is o)] = c
        say("  " + c.line())
        if c.acceptable:
            return done(c)
    if meeting:  # each meets the tolerance here, none on the finer model
        return done(meeting[0])
    start = best_outcome(grasped)
    if start.result is not None and grasp_insertions > 0:
        spec = start.grasp
        assert spec is not None
        say(f"grasp at {spec.position_mm:.2f} mm, whole-stitch optimiser (centre and pull)"
            " ...")
        opt = checked(_optimised(dataclasses.replace(scenario, grasp=spec), start,
                                 f"grasp at {spec.position_mm:.2f} mm, optimised centre and "
                                 "pull", tol_mm, grasp_insertions, True, log))
        tried.append(opt)
        say("  " + opt.line())
        if opt.acceptable:
            return done(opt)
    return done(best_outcome(tried))


def check_on_finer(scenario: Scenario, outcome: Outcome, tol_mm: float = DEFAULT_TOL_MM,
                   refine: str = RESOLUTION_CHECK) -> Outcome:
    """The outcome with its plan (needle and grasp poses per step) executed on the next
    finer model: ``scenario`` (with the outcome's grasp) refined once by ``refine``, at the
    plan's own insertion step (``resolution.same_step``).

    Args:
        scenario: the stitch the plan was made on.
        outcome: an outcome with an insertion (``outcome.result``).
        tol_mm: the exit error to reach on the finer model, mm.
        refine: a ``resolution.REFINEMENTS`` name.

    Returns:
        A copy with ``on_finer_mm`` (the exit error there, mm), ``holds_on_finer`` and one
        insertion more; where the finer run fails, ``finer_note`` says why and it does not
        hold; where the finer model is not a valid scenario, it is not checked
        (``holds_on_finer`` None, ``finer_note`` why).
    """
    assert outcome.result is not None
    held = dataclasses.replace(scenario, grasp=outcome.grasp)
    try:
        finer = refined(held, 1, same_step(refine))
    except InputError as exc:
        return dataclasses.replace(outcome, finer_note=f"not checked: {exc}")
    try:
        r = execute(outcome.result.path, finer, name=outcome.result.plan)
    except (ConvergenceError, InsertionEnded) as exc:
        return dataclasses.replace(outcome, insertions=outcome.insertions + 1,
                                   holds_on_finer=False,
                                   finer_note=str(exc).splitlines()[0])
    return dataclasses.replace(outcome, insertions=outcome.insertions + 1,
                               on_finer_mm=r.exit_error_mm,
                               holds_on_finer=bool(r.exit_error_mm <= tol_mm))


def grasp_outcome(scenario: Scenario, spec: GraspSpec, tol_mm: float = DEFAULT_TOL_MM
                  ) -> Outcome:
    """The aim rule with the grasp ``spec``: one counter-traction candidate.

    Args:
        scenario: the stitch (its own ``grasp`` is replaced by ``spec``).
        spec: the grasp to try.
        tol_mm: the exit error to reach, mm.

    Returns:
        The candidate's ``Outcome`` (exit error None where the insertion failed).
    """
    name = f"grasp at {spec.position_mm:.2f} mm, {_motion(spec)}, aim rule"
    return _aim(dataclasses.replace(scenario, grasp=spec), name, tol_mm, spec)


def best_outcome(outcomes: list[Outcome]) -> Outcome:
    """The outcome with the smallest exit error (the first if all failed).

    Args:
        outcomes: at least one outcome.

    Returns:
        The outcome of smallest ``exit_error_mm``, or ``outcomes[0]`` if none has one.
    """
    valid = [o for o in outcomes if o.exit_error_mm is not None]
    return min(valid, key=lambda o: o.exit_error_mm) if valid else outcomes[0]


def least_invasive(outcomes: list[Outcome]) -> Outcome | None:
    """Among the grasp outcomes that meet the tolerance within the force limit, the one
    with the smallest peak grasp force (ties within ``FORCE_TIE_N``: the smaller largest
    principal stretch); None if none meets it.

    Args:
        outcomes: grasp outcomes (``grasp_outcome``).

    Returns:
        The chosen outcome, or None.
    """
    meeting = [o for o in outcomes if o.meets_tolerance]
    if not meeting:
        return None
    least = min(o.grasp_force_N for o in meeting)
    ties = [o for o in meeting if o.grasp_force_N <= least + FORCE_TIE_N]
    return min(ties, key=lambda o: o.result.tissue_load.max_principal_stretch)


def by_invasiveness(outcomes: list[Outcome]) -> list[Outcome]:
    """The grasp outcomes that meet the tolerance within the force limit, the least
    invasive first (``least_invasive`` applied to what is left, in turn).

    Args:
        outcomes: grasp outcomes (``grasp_outcome``).

    Returns:
        Those outcomes, ordered; empty if none meets the tolerance.
    """
    left = [o for o in outcomes if o.meets_tolerance]
    ordered = []
    while left:
        chosen = least_invasive(left)
        ordered.append(chosen)
        left.remove(chosen)
    return ordered


def _motion(spec: GraspSpec) -> str:
    if spec.holds_in_place:
        return "hold"
    return f"pull ({spec.pull_mm[0]:+.2f}, {spec.pull_mm[1]:+.2f}) mm"
