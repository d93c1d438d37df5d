"""The insertion loop (the paper's Algorithm 1): the step, creep, tear and exit policy.

Each cut step n = 1, 2, ...:

1. the needle turns: the cut length is IS = R * step_rad (a nominal run), or the length
   that brings the tip to the commanded needle angle (executing a ``NeedlePath``: a 1-D
   secant solve per step, each trial a new tip point and an equilibrium);
2. the new tip material point (eq. 10, ``tip.find_new_tip``);
3. the driver (a planner, a path, or a fixed centre) chooses the needle centre;
4. the equilibrium with every track point on the needle's arc (``problem``), warm-started
   by the last increment moved with the tip (``predictor``).

The cut steps end when the next tip point would lie within ``needle.breakthrough_mm`` of
the top edge. A step that fails with its tip that close to the surface (within
``TEAR_DEPTH_FACTOR`` breakthrough depths), after the track has been deeper than that, ends
the cut steps: the result's ``end_reason`` says "tear" where less than
``needle.breakthrough_mm`` of (deformed) material is left over the tip, else
"numerical_failure" (the message kept). Otherwise, deeper or still next to the entry, the
failure is raised.
Then the tip creeps on in sub-steps (each replacing the last step) until it meets the
surface, and the exit point is solved exactly as the crossing of the needle circle with the
deformed top surface and held on the arc in a last equilibrium without the cutting force.

The loop holds no tissue state of its own: every step makes a new immutable
``InsertionState`` from the previous one; undoing a step is going back to it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from stitchsim.errors import ConvergenceError, InsertionEnded
from stitchsim.insertion.grasp import Grasp, spec_offset
from stitchsim.insertion.predictor import step_guess
from stitchsim.insertion.problem import Equilibrium, NeedleTissue, NeedleTrack, solve_equilibrium
from stitchsim.insertion.result import InsertionResult, PlanReport, StepRecord
from stitchsim.insertion.state import InsertionState
from stitchsim.insertion.summary import exit_crossing, summarise
from stitchsim.insertion.tip import find_new_tip
from stitchsim.needle import friction_magnitudes
from stitchsim.needle_path import GraspPath, NeedlePath
from stitchsim.rkpm.linalg import single_threaded_openblas
from stitchsim.scenario import Scenario

#: A step that fails with its tip within this many breakthrough depths of the surface ends
#: the cut steps (a tear or a numerical failure, see ``InsertionLoop._ended``); deeper, the
#: failure is raised.
TEAR_DEPTH_FACTOR = 4.0
#: Executing a path: a commanded needle angle counts as reached within this (rad).
POSE_ANGLE_TOL_RAD = 1e-9
#: ... with at most this many trial cut lengths per step, each in [0.1, 4] x IS.
POSE_MAX_TRIALS = 12

Progress = Callable[[int, int, str], None]


# ----------------------------------------------------------------- drivers
@dataclass
class PlannerContext:
    """What the insertion tells a planner after each new tip point (step ``step``).

    Attributes:
        step: the insertion step, 1, 2, ...
        kind: "cut" (a cut step), "creep" (the tip creeping to the surface, replacing the
            last step) or "exit" (the tip at the surface, no cutting force).
        creep_index: creep steps: 1, 2, ... in the order the tip creeps; otherwise 0.
        turn_rad: the step's rotation count, rad.
        previous_theta_rad: the needle angle at the last equilibrium, rad.
        initial_centre_mm: (2,) float, the needle centre at step 0, mm.
        previous_centre_mm: (2,) float, the needle centre of the last equilibrium, mm.
        desired_exit_mm: (2,) float, the desired exit point (reference), mm.
        tip_reference_mm: (2,) float, the new tip's reference point, mm.
        displacement: u(points), (n, 2) reference points mm -> (n, 2) mm, in the current
            state (the last equilibrium), as the needle holds the material there
            (``NeedleTissue.held_displacement``: the point a planner aims is held so).
        solve_with_centre: solve this step's equilibrium with a trial centre ((2,) mm);
            returns its u(points) function; raises ``ConvergenceError`` where the tissue
            cannot take the centre.
    """

    step: int
    kind: str
    #: creep steps: 1, 2, ... in the order the tip creeps; otherwise 0
    creep_index: int
    turn_rad: float
    previous_theta_rad: float
    initial_centre_mm: np.ndarray
    previous_centre_mm: np.ndarray
    desired_exit_mm: np.ndarray
    tip_reference_mm: np.ndarray
    #: u (n, 2) mm at reference points in the current state (the last equilibrium).
    displacement: Callable[[np.ndarray], np.ndarray]
    #: solve this step's equilibrium with a trial centre; returns its u(points) function.
    solve_with_centre: Callable[[np.ndarray], Callable[[np.ndarray], np.ndarray]]


class PlanRun(Protocol):
    """One run of a planner: moves the needle centre; holds that run's state only."""

    def next_centre(self, context: PlannerContext) -> np.ndarray:
        """The needle centre O for this step, (2,) float, mm."""
        ...

    def report(self) -> PlanReport:
        """What the run did, for the result."""
        ...


class Planner(Protocol):
    """A reusable planner: ``start`` gives a fresh run, so two runs never differ.

    Attributes:
        name: the planner's name in the result (``InsertionResult.plan``).
    """

    name: str

    def start(self, scenario: Scenario) -> PlanRun:
        """A fresh run of the planner on ``scenario``."""
        ...


class _Driver(Protocol):
    name: str
    #: sample the current centre (full Newton settings) before asking for a new one
    samples_current_centre: bool

    def target_theta_rad(self, step: int, turn_rad: float) -> float | None: ...

    def grasp_offset(self, step: int, kind: str, creep_index: int, turn_rad: float
                     ) -> np.ndarray: ...

    def next_centre(self, context: PlannerContext) -> np.ndarray: ...

    def report(self) -> PlanReport | None: ...


class _ScenarioGrasp:
    """The grasp of the scenario (``[grasp]``): its pull ramped in with the needle's turn
    (the rotation count); at the exit step the jaws stay where they were."""

    def __init__(self, scenario: Scenario):
        self.spec = scenario.grasp
        self.turn0 = 0.0 if scenario.bite.turn_sign < 0 else math.pi
        self.last_offset = np.zeros(2)

    def grasp_offset(self, step, kind, creep_index, turn_rad):
        if self.spec is None:
            return np.zeros(2)
        if kind != "exit":  # the exit step's angle is the pose angle, not the count
            self.last_offset = spec_offset(self.spec, turn_rad, self.turn0)
        return self.last_offset.copy()


class _FixedCentre(_ScenarioGrasp):
    name = "none"
    samples_current_centre = False

    def target_theta_rad(self, step, turn_rad):
        return None

    def next_centre(self, context):
        return context.previous_centre_mm

    def report(self):
        return None


class _PlannerDriver(_ScenarioGrasp):
    samples_current_centre = True

    def __init__(self, planner: Planner, scenario: Scenario):
        super().__init__(scenario)
        self.name = planner.name
        # a planner that only schedules the centre (no trial solves) skips the sample
        self.samples_current_centre = getattr(planner, "samples_current_centre", True)
        self.run = planner.start(scenario)

    def target_theta_rad(self, step, turn_rad):
        return None

    def next_centre(self, context):
        return self.run.next_centre(context)

    def report(self):
        return self.run.report()


class PathFollower:
    """Drives the insertion by a ``NeedlePath``: cut step n goes to cut pose n (centre and
    needle angle); beyond the path the needle keeps turning by ``step_rad`` about the last
    cut pose's centre; the j-th creep step takes the j-th creep pose's centre (beyond
    them, the last one's, or the last cut pose's); the exit step the exit pose's. The
    grasper (if the path has one) takes the same pose's jaw position.

    Args:
        path: the plan.
        turn_sign: the bite's turn sign (-1 clockwise, +1 counter-clockwise).
        name: the driver's name in the result.

    Raises:
        ValueError: the path has no cut pose.
    """

    samples_current_centre = False

    def __init__(self, path: NeedlePath, turn_sign: int, name: str = "path"):
        self.name = name
        self.path = path
        self.turn = turn_sign
        self.centres, self.angles = path.poses("cut")
        if len(self.angles) == 0:
            raise ValueError("the needle path has no cut pose")

    def grasp_offset(self, step, kind, creep_index, turn_rad):
        """The jaws' offset of the step's pose, (2,) float, mm (zero without a grasp)."""
        if self.path.grasp is None:
            return np.zeros(2)
        return self.path.grasp.offsets_mm[self.path.pose_index(step, kind, creep_index)].copy()

    def target_theta_rad(self, step: int, turn_rad: float) -> float:
        """The commanded needle angle of cut step ``step``, rad (``turn_rad`` unused)."""
        if step <= len(self.angles):
            return float(self.angles[step - 1])
        return float(self.angles[-1] + self.turn * self.path.step_rad
                     * (step - len(self.angles)))

    def next_centre(self, context: PlannerContext) -> np.ndarray:
        """The centre of the step's pose (``NeedlePath.pose_index``), (2,) float, mm."""
        return self.path.centre_mm[self.path.pose_index(context.step, context.kind,
                                                        context.creep_index)].copy()

    def report(self):
        """None: no plan report."""
        return None


# -------------------------------------------------------------------- loop
@dataclass(frozen=True)
class _Step:
    state: InsertionState
    raw_theta: float  # the needle angle before the never-turn-back rule


class InsertionLoop:
    """Runs one insertion on ``tissue`` driven by ``driver`` (see the module docstring).

    Args:
        tissue: the tissue and needle constants of the insertion.
        driver: what sets the needle centre (and angle, and jaws' offset) each step: a
            planner, a ``PathFollower`` or the fixed centre.
        progress: called as ``progress(done, total, label)`` after each step; None: not.
        started: ``time.perf_counter()`` at the start (for the result's wall time, s).
        grasp: the held material of a counter-traction plan; None: the needle alone.

    Attributes:
        commands: every accepted step's (step, kind, centre (2,) mm, needle angle rad,
            jaws' offset (2,) mm).
        pose_miss_max_rad: the largest miss of a commanded needle angle so far, rad.
        trial_tip: (2,) float, the tip of the step being tried (reference, mm), or None.
        end_reason: what ended the insertion (``END_REASONS``).
        end_message: why, in words.
    """

    def __init__(self, tissue: NeedleTissue, driver: _Driver, progress: Progress | None,
                 started: float, grasp: Grasp | None = None):
        self.tissue = tissue
        self.driver = driver
        self.progress = progress
        self.started = started
        #: the held material of a counter-traction plan (None: the needle alone)
        self.grasp = grasp
        #: every accepted step's (step, kind, centre, needle angle, jaws' offset): what the
        #: needle and the grasper did
        self.commands: list[tuple[int, str, np.ndarray, float, np.ndarray]] = []
        self.pose_miss_max_rad = 0.0
        self.trial_tip: np.ndarray | None = None  # the tip of the step being tried
        #: what ended the insertion (``END_REASONS``) and why, in words
        self.end_reason = "exit"
        self.end_message = ""

    # ------------------------------------------------------------ one step
    def advance(self, state: InsertionState, n: int, tip: np.ndarray, turn_new: float,
                kind: str = "cut", creep_index: int = 0) -> _Step:
        """Add the tip point, let the driver choose the centre, solve the equilibrium.

        Args:
            state: the last equilibrium.
            n: the step's number.
            tip: (2,) float, the new tip's reference point, mm.
            turn_new: the step's rotation count, rad.
            kind: "cut", "creep" or "exit" (the tip has broken through the surface, no
                cutting force).
            creep_index: creep steps: 1, 2, ...; otherwise 0.

        Returns:
            The step: its new ``InsertionState`` and the needle angle before the
            never-turn-back rule (rad).

        Raises:
            ConvergenceError: the equilibrium cannot be found, or the planner returned an
                invalid centre.
        """
        tissue, sc = self.tissue, self.tissue.scenario
        track = state.track.with_point(tissue.disc, tip,
                                       tissue.held_over(tip, sc.needle.track_hold_radius_mm))
        forces = friction_magnitudes(track.points, tissue.friction)
        tip_load = tissue.tip_load(tip, len(track) - 1)
        if kind == "exit":
            tip_load = tip_load.scaled(0.0)
        # a cut step's last increment moves with the tip; creep and exit extrapolate linearly
        guess = step_guess(tissue.disc, state.history,
                           state.track.points[-1] if kind == "cut" else None, tip)
        where = f"{sc.source}: insertion step {n}"
        cache: dict[tuple, Equilibrium] = {}
        offset = self.driver.grasp_offset(n, kind, creep_index, turn_new)
        holds = () if self.grasp is None else (self.grasp.hold(offset),)

        def solve_with_centre(centre, trial: bool = False) -> Equilibrium:
            key = tuple(np.round(np.asarray(centre, dtype=float), 15))
            if key not in cache:
                # a planner's later trials start from the previous trial's solution
                start = cache[next(reversed(cache))].d_free if cache else guess
                cache[key] = solve_equilibrium(tissue, state, track,
                                               np.asarray(centre, dtype=float), forces,
                                               tip_load, start, where, trial, holds=holds)
            return cache[key]

        if self.driver.samples_current_centre:
            solve_with_centre(state.centre)  # the planner's first sample, full settings
        ctx = PlannerContext(
            step=n, kind=kind, creep_index=creep_index, turn_rad=turn_new,
            previous_theta_rad=state.theta_rad,
            initial_centre_mm=tissue.centre0.copy(), previous_centre_mm=state.centre.copy(),
            desired_exit_mm=np.array(sc.desired_exit_mm), tip_reference_mm=tip.copy(),
            displacement=tissue.held_displacement(state.d_free),
            solve_with_centre=lambda c: tissue.held_displacement(
                solve_with_centre(c, trial=True).d_free))
        centre = np.asarray(self.driver.next_centre(ctx), dtype=float)
        if centre.shape != (2,) or not np.all(np.isfinite(centre)):
            raise ConvergenceError(f"{where}: planner {self.driver.name!r} returned an "
                                   f"invalid centre {centre!r}")
        eq = solve_with_centre(centre)
        return self._record(state, n, turn_new, centre, track, forces, (tip_load,), eq,
                            offset)

    def _record(self, previous: InsertionState, n: int, turn: float, centre: np.ndarray,
                track, forces, tip_loads, eq: Equilibrium, grasp_offset: np.ndarray
                ) -> _Step:
        tissue = self.tissue
        m = len(track)
        on_track, cutting, ts = NeedleTrack(
            track, centre, tissue.radius, tissue.turn, forces, tip_loads
        ).needle_forces_on_tissue(eq.d_free, eq.multipliers[:m])
        grasp_force = (np.zeros(2) if self.grasp is None else
                       self.grasp.force_on_tissue(eq.multipliers[m:], tissue.thickness))
        on_needle = -on_track * tissue.thickness
        on_needle[-1] -= cutting * tissue.thickness  # the cutting reaction acts at the tip
        arm = ts.deformed - centre
        moment = float(np.sum(arm[:, 0] * on_needle[:, 1] - arm[:, 1] * on_needle[:, 0]))
        # the needle angle, continuous (no jump across +-pi) from the last one ...
        last = previous.records[-1].theta_rad if previous.records else tissue.theta0
        raw = float(math.atan2(arm[-1, 1], arm[-1, 0]))
        raw += 2 * math.pi * round((last - raw) / (2 * math.pi))
        # ... that never turns back: the exit point can lie a little behind the last tip on
        # the circle (the surface tents over the tip), but the needle does not return
        tip_angle = last if previous.records and tissue.turn * (raw - last) < 0 else raw
        record = StepRecord(
            step=n, theta_rad=tip_angle, turn_rad=turn, centre_mm=centre.copy(),
            tip_reference_mm=track.points[-1].copy(), tip_deformed_mm=ts.deformed[-1].copy(),
            insertion_force_N=float((forces.sum() + sum(tl.magnitude for tl in tip_loads))
                                    * tissue.thickness),
            needle_force_N=on_needle.sum(axis=0), needle_moment_Nmm=moment,
            newton_iterations=eq.iterations,
            constraint_violation_mm=float(np.max(np.abs(ts.rho - tissue.radius))),
            grasp_force_N=grasp_force,
            grasp_centre_mm=None if self.grasp is None else self.grasp.reference_mm
            + np.asarray(grasp_offset, dtype=float))
        state = InsertionState(
            track=track, d_free=eq.d_free, multipliers=eq.multipliers, centre=centre.copy(),
            forces=forces, tip_loads=tip_loads, turn_rad=turn, theta_rad=tip_angle,
            records=previous.records + (record,), history=previous.history + (eq.d_free,),
            previous=previous.without_previous(),
            grasp_offset_mm=np.asarray(grasp_offset, dtype=float).copy())
        return _Step(state, raw)

    def _accept(self, step: _Step, kind: str) -> InsertionState:
        s = step.state
        self.commands.append((s.records[-1].step, kind, s.centre.copy(), step.raw_theta,
                              s.grasp_offset_mm.copy()))
        return s

    def cut_to_angle(self, state: InsertionState, n: int, target: float, surface: float
                     ) -> tuple[_Step | None, np.ndarray]:
        """Cut step n to the commanded needle angle ``target``: secant on the cut length.

        Returns (the step, its tip), or (None, tip) when a trial tip reaches the surface
        (the tip breaks through before the needle gets to ``target``: the cut steps end).
        A target the secant cannot reach (the cut length bounded to [0.1, 4] IS, or a trial
        the tissue cannot take) keeps the closest trial; its miss is reported
        (``pose_miss_max_rad``).

        Args:
            state: the last equilibrium.
            n: the step's number.
            target: the commanded needle angle, rad.
            surface: the y above which a tip breaks through (H - breakthrough), mm.

        Raises:
            InsertionEnded: a trial tip left the tissue through a side or the bottom.
            ConvergenceError: the first trial's equilibrium cannot be found.
        """
        tissue = self.tissue
        R, turn = tissue.radius, tissue.turn
        W = tissue.scenario.tissue.width_mm
        s_min, s_max = 0.1 * tissue.segment, 4.0 * tissue.segment
        best: tuple[float, _Step, np.ndarray] | None = None
        previous: tuple[float, float] | None = None
        length = tissue.segment
        for trial in range(POSE_MAX_TRIALS):
            # the first trial is exactly a nominal step (so a plan replays bit for bit)
            turn_new = state.turn_rad + turn * (tissue.step_angle if trial == 0
                                                else length / R)
            tip = find_new_tip(tissue, state, turn_new)
            if tip[1] >= surface:
                if best is None or length > tissue.segment:
                    # the commanded angle lies beyond the surface: the tip breaks through on
                    # the way there (the cut steps end; the creep and exit policy takes over)
                    return None, tip
                break  # a cut shorter than IS next to the entry: keep the closest trial
            _check_inside(tip, W, n, tissue.scenario.source)
            self.trial_tip = tip
            try:
                step = self.advance(state, n, tip, turn_new)
            except ConvergenceError:
                if best is None:
                    raise
                break  # this cut length is too much for the tissue: keep the best so far
            miss = turn * (step.raw_theta - target)
            if best is None or abs(miss) < abs(best[0]):
                best = (miss, step, tip)
            if abs(miss) <= POSE_ANGLE_TOL_RAD:
                break
            slope = 1.0 / R if previous is None else (miss - previous[1]) / (length
                                                                              - previous[0])
            if not np.isfinite(slope) or slope <= 1e-3 / R:
                slope = 1e-3 / R
            previous = (length, miss)
            new_length = float(np.clip(length - miss / slope, s_min, s_max))
            if new_length == length:
                break
            length = new_length
        assert best is not None
        self.pose_miss_max_rad = max(self.pose_miss_max_rad, abs(best[0]))
        return best[1], best[2]

    # ----------------------------------------------------------------- run
    def run(self, max_steps: int | None = None) -> InsertionResult:
        """The insertion to the exit (OpenBLAS single-threaded: ``single_threaded_openblas``).

        Args:
            max_steps: most insertion steps (None: twice the half-turn's steps,
                pi / step_rad, plus 5).

        Returns:
            The ``InsertionResult``.

        Raises:
            InsertionEnded: the needle left the tissue or did not reach the exit.
            ConvergenceError: a step failed away from the surface.
        """
        with single_threaded_openblas():
            return self._run(max_steps)

    def _run(self, max_steps: int | None) -> InsertionResult:
        steps = self.steps(max_steps)
        while True:
            try:
                next(steps)
            except StopIteration as done:
                return done.value

    def steps(self, max_steps: int | None = None
              ) -> Generator[InsertionState, None, InsertionResult]:
        """The insertion one accepted step at a time: yields the state after each accepted
        cut and creep step, in order, and returns the ``InsertionResult`` after the exit
        step (``StopIteration.value``). The driver is asked for the centre inside each
        step, so a driver whose command is set between two ``next`` calls steers the
        needle step by step. ``run`` is this generator run to its end (under
        ``single_threaded_openblas``: a caller stepping it should hold that too, for the
        same results bit for bit).

        Args:
            max_steps: as ``run``.

        Yields:
            The ``InsertionState`` after each accepted cut and creep step.

        Returns:
            The ``InsertionResult`` (as ``StopIteration.value``).

        Raises:
            InsertionEnded: the needle left the tissue or did not reach the exit within
                ``max_steps``.
            ConvergenceError: a step failed away from the surface.
        """
        tissue, sc = self.tissue, self.tissue.scenario
        W, H = sc.tissue.width_mm, sc.tissue.height_mm
        expected_steps = int(math.ceil(math.pi / tissue.step_angle))
        limit = max_steps or 2 * expected_steps + 5
        state = tissue.initial_state()
        # Cut steps until the next tip (eq. 10) lies beyond the top edge. The final track
        # point is where that last candidate segment meets the top edge: added and
        # constrained to the arc, it is exactly where the arc leaves the deformed surface.
        # Where the deformed surface meets the needle circle at a grazing angle (thin,
        # sagging objects) the track runs just under the surface and the exit point is
        # ill-conditioned: a small change of a parameter can move it by a fraction of a mm.
        # The tip breaks through when less than needle.breakthrough_mm of material is left
        # above it (the thin layer tears; SVK would otherwise fold it flat under the load).
        surface = H - sc.needle.breakthrough_mm
        n = 0
        while True:
            last = state.track.points[-1]
            target = self.driver.target_theta_rad(n + 1, state.turn_rad)
            turn_new = state.turn_rad + tissue.turn * tissue.step_angle
            if target is None:
                tip = find_new_tip(tissue, state, turn_new)
                if tip[1] >= surface:
                    break
                _check_inside(tip, W, n + 1, sc.source)
            n += 1
            if n > limit:
                raise InsertionEnded("exit_not_reached",
                                     f"{sc.source}: the needle did not exit the tissue "
                                     f"within {limit} steps")
            try:
                if target is None:
                    step = self.advance(state, n, tip, turn_new)
                else:
                    self.trial_tip = None
                    step, tip = self.cut_to_angle(state, n, target, surface)
                    if step is None:
                        break
            except InsertionEnded:
                raise  # a physical end (the tip left the tissue) is never a tear
            except ConvergenceError as exc:
                if target is not None:
                    tip = self.trial_tip
                # near the surface the insertion ends here: a tear where the layer over the
                # tip is thinner than the breakthrough depth, else a numerical failure; not
                # while the needle has not yet been deeper than that (the entry's wound: the
                # tip has not come back up to the surface, and no exit lies there)
                shallow = TEAR_DEPTH_FACTOR * max(sc.needle.breakthrough_mm, 0.05)
                if (tip is None or H - tip[1] > shallow
                        or H - float(state.track.points[:, 1].min()) <= shallow):
                    raise
                self._ended(state, tip, exc)
                break
            state = self._accept(step, "cut")
            if self.progress:
                self.progress(min(n, expected_steps), expected_steps,
                              f"theta {state.theta_rad:+.2f} rad")
            yield state
        if not state.records:
            raise InsertionEnded("left_tissue",
                                 f"{sc.source}: the needle left the tissue at the first step")
        # constraint points closer than this make the track constraints nearly dependent
        min_separation = 0.5 * sc.tissue.needle_spacing_mm
        # Creep: the tip advances toward the surface in sub-steps of min_separation / 2,
        # each replacing the last tip (whose segment grows), so the state in which the tip
        # meets the surface does not jump when a parameter changes the number of full steps.
        creep = 0.5 * min_separation
        creep_index = 0
        while len(state.track) >= 2:
            base = state.track.points[-2]
            length = np.linalg.norm(last - base) + creep
            direction = (last - base) / np.linalg.norm(last - base)
            back = state.previous
            candidate = find_new_tip(tissue, state, state.turn_rad, base=base, segment=length,
                                     guess=last + creep * direction)
            if candidate[1] >= surface or not 0.0 <= candidate[0] <= W:
                tip = candidate
                break
            turn_new = back.turn_rad + tissue.turn * length / tissue.radius
            creep_index += 1
            try:
                step = self.advance(back, state.n_steps, candidate, turn_new, kind="creep",
                                    creep_index=creep_index)
            except InsertionEnded:
                raise
            except ConvergenceError as exc:
                tip = candidate  # the insertion ends here: keep the last tip
                self._ended(state, candidate, exc)
                break
            state = self._accept(step, "creep")
            last = candidate
            yield state
        n = state.n_steps
        if tip[1] > last[1]:
            fraction = min(1.0, (H - last[1]) / (tip[1] - last[1]))
            exit_point = last + fraction * (tip - last)
        else:
            exit_point = last.copy()
        exit_point[1] = H
        # where the arc actually leaves the deformed surface, next to that point (so the
        # final constraint starts satisfied); on a grazing exit the arc may not cross
        # nearby, and the surface point above the tear is taken
        crossing = exit_crossing(tissue, state, near=float(exit_point[0]),
                                 window=2 * tissue.segment)
        if crossing is not None:
            exit_point[0] = crossing[0]
        if not 0.0 <= exit_point[0] <= W:
            raise InsertionEnded("left_tissue",
                                 f"{sc.source}: the needle reaches the top edge outside the "
                                 f"block at X = {exit_point[0]:.3f} mm")
        rel = exit_point + tissue.held_displacement(state.d_free)(
            exit_point[None, :])[0] - state.centre
        exit_theta = float(math.atan2(rel[1], rel[0]))
        base_state = state
        if np.linalg.norm(exit_point - last) < min_separation and n >= 1:
            # too close to the last tip for a constraint of its own: the tip moves there
            base_state = state.previous
            n -= 1
        try:
            final = self._accept(self.advance(base_state, n + 1, exit_point, exit_theta,
                                              kind="exit"), "exit")
            constrained = True
        except InsertionEnded:
            raise
        except ConvergenceError as exc:
            # the final equilibrium with the exit point on the arc fails: report the exit
            # from the last equilibrium, and say so (a numerical failure unless the layer
            # had already torn)
            if self.end_reason == "exit":
                self.end_reason = "numerical_failure"
                self.end_message = f"the final equilibrium at the exit failed: {exc}"
            final = state
            self.commands.append((n + 1, "exit", state.centre.copy(), exit_theta,
                                  state.grasp_offset_mm.copy()))
            constrained = False
        if self.progress:
            self.progress(expected_steps, expected_steps, "exit")
        return summarise(tissue, final, exit_point, constrained, self.path(), self.driver.name,
                         self.started, self.driver.report(), self.pose_miss_max_rad,
                         self.grasp, end_reason=self.end_reason,
                         end_message=self.end_message)

    def _ended(self, state: InsertionState, tip: np.ndarray, exc: ConvergenceError) -> None:
        """A step near the surface failed with ``exc``: record whether that is the layer
        tearing (a physical event: less than ``needle.breakthrough_mm`` of material, in the
        deformed configuration of the last equilibrium, left between the tip and the top
        surface above it) or a numerical failure (the message kept)."""
        layer = layer_above_mm(self.tissue, state, tip)
        limit = self.tissue.scenario.needle.breakthrough_mm
        if layer <= limit:
            self.end_reason = "tear"
            self.end_message = (f"the layer over the tip tore ({layer:.3f} mm of material "
                                f"left, breakthrough {limit:g} mm)")
        else:
            self.end_reason = "numerical_failure"
            self.end_message = (f"{exc} ({layer:.3f} mm of material left over the tip, more "
                                f"than the breakthrough depth {limit:g} mm: not a tear)")

    def path(self) -> NeedlePath:
        """The poses the needle went through, in order: every accepted cut and creep step
        (a creep replaces its step in the tissue, but the needle did move there), then the
        exit pose; the grasper's jaws at each.

        Returns:
            The ``NeedlePath`` (centres mm, angles rad).
        """
        grasp = None
        if self.grasp is not None:
            offsets = np.array([o for *_, o in self.commands]).reshape(-1, 2)
            grasp = GraspPath(self.grasp.reference_mm, self.grasp.width_mm,
                              self.grasp.reference_mm + offsets)
        return NeedlePath(np.array([c for _, _, c, _, _ in self.commands]).reshape(-1, 2),
                          np.array([t for _, _, _, t, _ in self.commands]),
                          tuple(k for _, k, _, _, _ in self.commands), self.tissue.step_angle,
                          grasp)


def layer_above_mm(tissue: NeedleTissue, state: InsertionState, tip: np.ndarray) -> float:
    """The material left over the reference point ``tip``: the deformed distance in
    ``state`` between it and the top-surface point of its material column (X = tip_x,
    Y = H).

    Args:
        tissue: the tissue.
        state: the equilibrium to measure in.
        tip: (2,) float, a reference point, mm.

    Returns:
        The distance, mm.
    """
    H = tissue.scenario.tissue.height_mm
    top = np.array([tip[0], H], dtype=float)
    points = np.vstack([np.asarray(tip, dtype=float), top])
    u = tissue.displacement_function(state.d_free)(points)
    return float(np.linalg.norm((points[1] + u[1]) - (points[0] + u[0])))


def _check_inside(tip: np.ndarray, width: float, step: int, source: str) -> None:
    if not (0.0 <= tip[0] <= width and tip[1] >= 0.0):
        raise InsertionEnded(
            "left_tissue", f"{source}: step {step}: the needle tip left the tissue through a "
            f"side or the bottom at X = {tip.round(3).tolist()}")


def simulate(scenario: Scenario, planner: Planner | None = None,
             progress: Progress | None = None, max_steps: int | None = None
             ) -> InsertionResult:
    """Run the insertion of ``scenario`` to the exit (the paper's Algorithm 1).

    Args:
        scenario: the tissue, needle, bite and solver settings.
        planner: moves the needle centre each step (``OpenLoopPlanner``,
            ``ClosedLoopPlanner``, ...); None: the centre stays fixed, the paper's unplanned
            insertion.
        progress: called as ``progress(done, total, label)`` after each step.
        max_steps: most insertion steps (None: twice the half-turn's steps, pi / step_rad,
            plus 5).

    Returns:
        The ``InsertionResult``: exit error (mm), the steps, the needle path (the plan a
        robot executes), the tissue load and what ended the insertion (``end_reason``).

    Raises:
        InsertionEnded: the needle left the tissue or did not reach the exit (a
            ConvergenceError whose ``outcome`` names the physical end).
        ConvergenceError: an equilibrium or a new tip point cannot be found (naming the step
            and the residual).
        InputError: the scenario's solver backend is not available here.
    """
    started = time.perf_counter()  # wall_time_s counts the model's set-up too
    tissue = NeedleTissue(scenario)
    driver: _Driver = (_FixedCentre(scenario) if planner is None
                       else _PlannerDriver(planner, scenario))
    grasp = None if scenario.grasp is None else Grasp.of_spec(tissue, scenario.grasp)
    return InsertionLoop(tissue, driver, progress, started, grasp).run(max_steps)


def execute(path: NeedlePath, scenario: Scenario, progress: Progress | None = None,
            name: str = "path") -> InsertionResult:
    """Execute a needle path on the tissue of ``scenario``.

    Each cut step brings the needle to the commanded angle about the commanded centre (see
    ``PathFollower``). On the tissue the path was planned on, this reproduces the planning
    run. A path with a grasp (``path.grasp``) holds and moves the tissue by it, whatever the
    scenario's ``[grasp]``.

    Args:
        path: the plan (needle centre, mm, and angle, rad, per step; optionally the grasp).
        scenario: the tissue to execute it on (e.g. a perturbed one).
        progress: called as ``progress(done, total, label)`` after each step.
        name: the plan's name in the result.

    Returns:
        The ``InsertionResult`` of the executed path.

    Raises:
        InsertionEnded: the needle left the tissue or did not reach the exit.
        ConvergenceError: an equilibrium or a new tip point cannot be found.
        InputError: the scenario's solver backend is not available here.
    """
    started = time.perf_counter()
    tissue = NeedleTissue(scenario)
    driver = PathFollower(path, scenario.bite.turn_sign, name)
    grasp = None if path.grasp is None else Grasp.of_path(tissue, path.grasp)
    return InsertionLoop(tissue, driver, progress, started, grasp).run()
