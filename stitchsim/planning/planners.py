"""Path planning: move the needle centre so the needle exits where intended (Algorithm 2).

The paper's rule, each time a tip point is added at step n:

    O(t_n) = O(t_0) + u(X_exit, t_n)                                   (Algorithm 2)

keeps the needle centre at a fixed offset from the (moving) desired exit point.

Formulations (``OpenLoopPlanner(mode=...)``):

* ``"aim"`` (default): keep the desired exit point *on the needle circle*,
  |x(X_exit; O_n) - O_n| = R, at each new equilibrium, moving the centre along the line
  from the exit point to the centre (one condition, a 1D secant on re-solves of the
  step). At the end the circle passes through the desired exit material point, so the
  needle leaves the surface there. This keeps Algorithm 2's idea (compensate the exit
  point's displacement) but not its second condition (keep the exit point at the same
  angle about the centre), which fails where the exit point follows the needle: with
  J = du(X_exit)/dO near 1, O = O_0 + u(X_exit; O) has its fixed point 1 / (1 - J) away
  and any iteration on it creeps or diverges, while along the radial line the response
  is weaker.
* ``"literal"``: Algorithm 2 as written, u(X_exit) from the last equilibrium, i.e. before
  the new centre is applied (explicit, lagged by one step). Its error feeds back only at
  the next step, so where J approaches 1 it overshoots and oscillates.

``iterative_plan`` re-simulates the whole insertion and corrects a one-parameter family
of trajectories (the aim target shifted along the surface) by secant steps on the signed
exit error (shooting). ``ClosedLoopPlanner`` servos the centre on a measured displacement
of the desired exit point of the *true* tissue (a tracked surface marker, optionally
noisy). A plan is what a robot executes: the planned run's ``path`` (needle centre and
angle per step, ``NeedlePath``); ``stitchsim.insertion.execute(path, tissue)`` drives an
insertion by those poses, e.g. an open-loop plan on a tissue other than the one it was
planned on.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stitchsim.errors import ConvergenceError
from stitchsim.insertion import InsertionResult, Planner, PlannerContext, PlanReport, simulate
from stitchsim.insertion.loop import Progress
from stitchsim.needle_path import NeedlePath
from stitchsim.scenario import Scenario

OPEN_LOOP_MODES = ("aim", "literal")
#: iterative shooting stops when the exit moves less than this per mm of target shift
MIN_SHOOTING_SLOPE = 0.05


@dataclass(frozen=True)
class OpenLoopPlanner:
    """Algorithm 2 on the model the insertion runs on (see the module docstring).

    A planner is configuration only: ``start`` gives each insertion a fresh run, so the
    same planner gives the same plan every time.

    Attributes:
        mode: ``"aim"`` or ``"literal"`` (``OPEN_LOOP_MODES``; the module docstring).
        target_offset_mm: (x, y) shift of the aim target from the desired exit point
            (reference), mm.
        max_move_mm: the most the centre moves per step, mm ("aim": a rate limit; large
            jumps tear the entry).
        tol_mm: the aim rule's tolerance on how far the circle misses the target, mm.
        max_iterations: equilibrium solves per step for the aim rule's secant.
        name: the planner's name in the result (``InsertionResult.plan``).

    Raises:
        ValueError: ``mode`` is not one of ``OPEN_LOOP_MODES``.
    """

    mode: str = "aim"
    target_offset_mm: tuple[float, float] = (0.0, 0.0)
    max_move_mm: float = 1.0  # per step ("aim": a rate limit; large jumps tear the entry)
    tol_mm: float = 1e-6
    max_iterations: int = 20
    name: str = "open-loop"

    def __post_init__(self):
        if self.mode not in OPEN_LOOP_MODES:
            raise ValueError(f"mode must be one of {OPEN_LOOP_MODES}, got {self.mode!r}")

    def start(self, scenario: Scenario | None = None) -> _AimRun:
        """A fresh run of the planner (``scenario`` unused)."""
        return _AimRun(self)


class _AimRun:
    """One insertion's run of an ``OpenLoopPlanner`` (or ``ClosedLoopPlanner``)."""

    def __init__(self, planner: OpenLoopPlanner):
        self.planner = planner
        self.offset = np.asarray(planner.target_offset_mm, dtype=float)
        self.slope: list[float] = []
        #: re-solves of the step (the aim rule's secant) / measurements (closed loop) per step
        self.iterations: list[int] = []
        #: (insertion step, how far in mm the chosen centre's circle misses the exit point)
        self.aim_misses: list[tuple[int, float]] = []

    def report(self) -> PlanReport:
        if not self.aim_misses:
            return PlanReport(plan=self.planner.name)
        step, worst = max(self.aim_misses, key=lambda sm: sm[1])
        return PlanReport(plan=self.planner.name, aim_miss_last_mm=self.aim_misses[-1][1],
                          aim_miss_max_mm=worst, aim_miss_max_step=step)

    def target(self, ctx: PlannerContext, u_exit: np.ndarray) -> np.ndarray:
        """Algorithm 2's centre for a displacement u of the desired exit point."""
        return ctx.initial_centre_mm + u_exit + self.offset

    def next_centre(self, ctx: PlannerContext) -> np.ndarray:
        p = self.planner
        exit_point = ctx.desired_exit_mm[None, :]
        if p.mode == "literal":
            return self.target(ctx, ctx.displacement(exit_point)[0])
        return self._aim(ctx, lambda c: ctx.solve_with_centre(c)(
            (ctx.desired_exit_mm + self.offset)[None, :])[0], p.tol_mm,
            f"open-loop planner, step {ctx.step}")

    def _aim(self, ctx: PlannerContext, displacement_of_target, tol: float,
             where: str) -> np.ndarray:
        """Centre on the line from the desired exit point whose circle passes through it;
        ``displacement_of_target(centre)`` is u at the target with the needle there."""
        target = ctx.desired_exit_mm + self.offset
        radius = np.linalg.norm(ctx.initial_centre_mm - ctx.desired_exit_mm)
        centre, miss = aim_centre(lambda c: target + displacement_of_target(c),
                                  ctx.previous_centre_mm, radius, tol,
                                  self.planner.max_iterations, where, self.iterations,
                                  self.planner.max_move_mm, self.slope)
        self.aim_misses.append((ctx.step, miss))
        return centre


def aim_centre(exit_position: Callable[[np.ndarray], np.ndarray], start: np.ndarray,
               radius: float, tol: float, max_iterations: int, where: str,
               counter: list[int] | None = None, max_move: float = np.inf,
               slope_memory: list[float] | None = None) -> tuple[np.ndarray, float]:
    """Solve |x_e(O) - O| = R for O on the line through ``start`` toward x_e (secant in the
    signed distance t along it), moving at most ``max_move`` mm.

    Where the exit point follows the centre almost exactly (the track already passes next
    to it, at the end of the stitch) the gap cannot be changed: the best centre found is
    kept. A trial centre whose equilibrium raises ``ConvergenceError`` is backed off from.

    Args:
        exit_position: ``exit_position(O)`` is the deformed exit point x_e, (2,) float mm,
            with the needle centre at O ((2,) float, mm).
        start: (2,) float, the centre to start from, mm.
        radius: the needle radius R, mm.
        tol: the tolerance on |gap|, mm.
        max_iterations: evaluations of ``exit_position`` at most (the start's included).
        where: names the caller in the error message.
        counter: if given, the evaluations used are appended to it.
        max_move: the most the centre moves from ``start``, mm.
        slope_memory: if given, holds d gap / d t (dimensionless) from one call to the
            next (the last secant slope; 1 is the rigid-tissue value).

    Returns:
        The centre ((2,) float, mm) and its |gap| (mm), how far its circle misses the exit
        point.

    Raises:
        ConvergenceError: no evaluated centre gave a finite gap.
    """
    o0 = np.asarray(start, dtype=float)
    x0 = exit_position(o0)
    direction = (o0 - x0) / np.linalg.norm(o0 - x0)  # from the exit point to the centre

    def gap(t: float, x: np.ndarray | None = None) -> float:
        o = o0 + t * direction
        if x is None:
            try:
                x = exit_position(o)
            except ConvergenceError:
                return math.nan  # the tissue cannot take this move (see below)
        return float(np.linalg.norm(x - o) - radius)

    samples = [(0.0, gap(0.0, x0))]
    # d gap / d t = 1 - (how much the exit point follows the centre); the last step's
    # estimate (slope_memory) saves solves, 1 is the rigid-tissue value
    slope0 = slope_memory[0] if slope_memory else 1.0
    t = float(np.clip(-samples[0][1] / slope0,
                      -max_move, max_move))
    k = 1
    while abs(samples[-1][1]) > tol and k < max_iterations:
        if t == samples[-1][0]:
            break  # at the move limit
        g = gap(t)
        k += 1
        if not math.isfinite(g):
            # the equilibrium failed (the tissue folds under the needle): back off
            t = 0.5 * (t + samples[-1][0])
            if abs(t - samples[-1][0]) < 1e-3:
                break
            continue
        samples.append((t, g))
        (t0, g0), (t1, g1) = samples[-2], samples[-1]
        slope = (g1 - g0) / (t1 - t0)
        if not np.isfinite(slope) or abs(slope) < 1e-3:
            break
        if slope_memory is not None:
            slope_memory[:] = [slope]
        t = float(np.clip(t1 - g1 / slope, -max_move, max_move))
    if counter is not None:
        counter.append(k)
    t_best, g_best = min(samples, key=lambda tg: abs(tg[1]))
    if not np.isfinite(g_best):
        raise ConvergenceError(f"{where}: aiming the needle produced a non-finite gap")
    return o0 + t_best * direction, abs(g_best)


@dataclass(frozen=True)
class ClosedLoopPlanner(OpenLoopPlanner):
    """Servo the centre on measurements of the true displacement of the desired exit point.

    The rule is the default open-loop one ("aim": the desired exit point on the needle
    circle, at most ``max_move_mm`` per step), but each evaluation moves the centre on the
    *true* tissue and reads the marker's position there (a camera tracking a surface marker)
    instead of predicting it with the nominal model. Measurements carry Gaussian noise of
    ``noise_mm`` per component (seeded: deterministic, the same for every run); with noise
    the servo stops at the noise level. With a perfect model and no noise this is the
    open-loop plan exactly.

    Attributes:
        noise_mm: the standard deviation of the measurement noise per component, mm.
        seed: the noise generator's seed.
        name: the planner's name in the result.

    The other fields are ``OpenLoopPlanner``'s.

    Raises:
        ValueError: ``noise_mm`` is negative (or ``mode`` is not a mode).
    """

    noise_mm: float = 0.0
    seed: int = 0
    name: str = "closed-loop"

    def __post_init__(self):
        super().__post_init__()
        if not self.noise_mm >= 0:
            raise ValueError("noise_mm must be >= 0")

    def start(self, scenario: Scenario | None = None) -> _ServoRun:
        """A fresh run of the servo, its noise reseeded (``scenario`` unused)."""
        return _ServoRun(self)


class _ServoRun(_AimRun):
    def __init__(self, planner: ClosedLoopPlanner):
        super().__init__(planner)
        self.rng = np.random.default_rng(planner.seed)

    def measure(self, u: np.ndarray) -> np.ndarray:
        if self.planner.noise_mm == 0:
            return u
        return u + self.rng.normal(0.0, self.planner.noise_mm, size=2)

    def report(self) -> PlanReport:
        return dataclasses.replace(super().report(),
                                   closed_loop_measurements=int(sum(self.iterations)),
                                   measurement_noise_mm=self.planner.noise_mm)

    def next_centre(self, ctx: PlannerContext) -> np.ndarray:
        target = (ctx.desired_exit_mm + self.offset)[None, :]
        return self._aim(ctx, lambda c: self.measure(ctx.solve_with_centre(c)(target)[0]),
                         max(self.planner.tol_mm, self.planner.noise_mm),
                         f"closed-loop planner, step {ctx.step}")


def make_plan(nominal: Scenario, planner: Planner | None = None,
              progress: Progress | None = None) -> NeedlePath:
    """The plan a robot executes, found on the nominal model.

    ``execute(path, tissue)`` runs it on any tissue; ``simulate(nominal, planner)`` gives the
    planning run itself (its ``path`` is this plan, its ``report`` how well it did).

    Args:
        nominal: the model the plan is made on.
        planner: default the open-loop aim rule (Algorithm 2, ``OpenLoopPlanner()``).
        progress: called as ``progress(done, total, label)`` after each step.

    Returns:
        The ``NeedlePath``: needle centre (mm) and angle (rad) per step.

    Raises:
        InsertionEnded: the planning run's needle left the tissue or did not reach the exit.
        ConvergenceError: the planning run's equilibrium did not converge.
    """
    return simulate(nominal, planner or OpenLoopPlanner(), progress=progress).path


def iterative_plan(scenario: Scenario, tol_mm: float = 1e-3, max_runs: int = 4,
                   progress=None, log: Callable[[str], None] | None = None) -> InsertionResult:
    """Shooting on the whole insertion: Algorithm 2 ("aim", the default open-loop rule) with
    the target point shifted along the surface by p; a secant step on the signed under-bite
    e(p) per re-simulation.

    Run 1 is the open-loop plan (p = 0); run 2 shifts by -e(0) (the exit follows the
    target one-to-one to first order); later runs take secant steps. The shooting stops
    early, keeping the best run and saying why in its report's ``iterative_stopped``, when
    the exit does not follow the target (|de/dp| < MIN_SHOOTING_SLOPE, where a secant step
    would throw the target far off) or when a re-simulation does not converge. The best
    run is returned; its report lists every run's error and offset.

    Args:
        scenario: the stitch.
        tol_mm: stop once a run's exit error is at most this, mm.
        max_runs: insertions at most (>= 1).
        progress: called as ``progress(done, total, label)`` after each step of each run.
        log: called with one line per run (target offset and exit error, mm).

    Returns:
        The best run's ``InsertionResult``, named "iterative", its report with
        ``iterative_errors_mm`` and ``iterative_offsets_mm`` (p per run, mm) and
        ``iterative_stopped``.

    Raises:
        ValueError: ``max_runs`` < 1.
        ConvergenceError: the first run failed (``InsertionEnded`` where it ended
            physically); a later failure stops the shooting instead.
    """
    if max_runs < 1:
        raise ValueError("max_runs must be >= 1")
    direction = -scenario.bite.turn_sign  # +1: the entry lies at larger x than the exit
    offsets: list[float] = []
    errors: list[float] = []
    signed: list[float] = []
    best = None
    stopped = None
    p = 0.0
    for run in range(max_runs):
        planner = OpenLoopPlanner(target_offset_mm=(p, 0.0))
        try:
            r = simulate(scenario, planner, progress=progress)
        except ConvergenceError as exc:
            if best is None:
                raise
            stopped = f"run {run + 1} (target offset {p:+.4f} mm) failed: {exc}"
            break
        offsets.append(p)
        errors.append(r.exit_error_mm)
        signed.append(r.underbite_mm * direction)  # exit x minus desired x
        if log:
            log(f"iterative run {run + 1}: target offset {p:+.5f} mm -> exit error "
                f"{r.exit_error_mm:.5f} mm")
        if best is None or r.exit_error_mm < best.exit_error_mm:
            best = r
        if r.exit_error_mm <= tol_mm:
            break
        if run == 0:
            p = p - signed[-1]
        else:
            slope = (signed[-1] - signed[-2]) / (offsets[-1] - offsets[-2])
            if not np.isfinite(slope) or abs(slope) < MIN_SHOOTING_SLOPE:
                stopped = (f"the exit does not follow the aim target (d exit / d target = "
                           f"{slope:.3g} after run {run + 1})")
                break
            p = p - signed[-1] / slope
    report = best.report or PlanReport(plan="iterative")
    return dataclasses.replace(best, plan="iterative", report=dataclasses.replace(
        report, plan="iterative", iterative_errors_mm=errors, iterative_offsets_mm=offsets,
        iterative_stopped=stopped))
