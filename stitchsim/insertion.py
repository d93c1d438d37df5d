"""The needle insertion simulation (the paper's Algorithm 1), quasi-static.

Each step n = 1, 2, ...:

1. the needle turns by step_rad: theta_n = theta_0 + turn_sign * n * step_rad;
2. the new tip material point X_n (reference) is found by minimising eq. 10,
       C(X) = (|X + u(X) - O| - R)^2 + (|X - X_{n-1}| - IS)^2,   IS = R * step_rad,
   with Levenberg-Marquardt (``scipy.optimize.least_squares(method="lm")``, exact
   Jacobian from the deformation gradient), starting from eq. 11;
3. the planner, if any, moves the centre O (Algorithm 2 plugs in here);
4. equilibrium of the tissue with every track point on the needle's arc (Lagrange
   multipliers, eq. 7), friction along the inserted length and the cutting
   force at the tip (eqs. 4, 8, 9; spread over ``needle.cutting_radius_mm`` of material):
   Newton with the consistent tangent including the constraint curvature and the
   follower loads (see ``needle``), warm-started by linear extrapolation of the last two
   steps, with load stepping as a fallback.

The loop ends when the new tip point would lie outside the top edge: the needle
exits during that turn. The exit point is then solved exactly as the crossing of
the needle circle with the deformed top surface, |x(s, H) - O| = R, and mapped
back to the reference configuration (s, H). The exit error is the reference
distance from the desired exit point (the under-bite), plus the deformed one.

Forces: the paper's friction (N/mm) and cutting force (N) are per object; the
2D model carries forces per mm of thickness, so both are divided by
``tissue.thickness_mm``. Reported forces are per object again (N).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp
from scipy.optimize import brentq, least_squares

from stitchsim.errors import ConvergenceError
from stitchsim.needle import friction_magnitudes, initial_tip_guess, tip_load_points, track_state
from stitchsim.rkpm.discretization import Discretization
from stitchsim.rkpm.linalg import SparseSolver
from stitchsim.rkpm.model import RKPMModel, graded_particles, inversion_message
from stitchsim.rkpm.solver import Linearization, NewtonSettings, continuation, newton
from stitchsim.scenario import Scenario


# ----------------------------------------------------------------- planner hook
@dataclass
class PlannerContext:
    """What the insertion tells a planner after each new tip point (step n)."""

    step: int
    theta_rad: float
    initial_centre_mm: np.ndarray
    previous_centre_mm: np.ndarray
    desired_exit_mm: np.ndarray
    tip_reference_mm: np.ndarray
    #: u (n, 2) mm at reference points in the current state (the last equilibrium).
    displacement: Callable[[np.ndarray], np.ndarray]
    #: solve this step's equilibrium with a trial centre; returns its u(points) function.
    solve_with_centre: Callable[[np.ndarray], Callable[[np.ndarray], np.ndarray]]


class Planner(Protocol):
    """Moves the needle centre. ``next_centre`` is called after each new tip point."""

    name: str

    def next_centre(self, context: PlannerContext) -> np.ndarray: ...


# -------------------------------------------------------------------- results
@dataclass
class StepRecord:
    """One insertion step. ``theta_rad`` is the needle's pose angle: the polar angle (rad,
    CCW from +x, about the centre) of the deformed tip point, i.e. where the needle tip is;
    ``turn_rad`` is the nominal rotation count (theta_0 + turn_sign * n * step_rad) that
    sets the track growth (eq. 10). They differ by how far the tissue has moved along the
    needle (25 degrees on the sagging 3x10 object)."""

    step: int
    theta_rad: float
    centre_mm: np.ndarray
    tip_reference_mm: np.ndarray
    tip_deformed_mm: np.ndarray
    insertion_force_N: float  # friction + cutting along the needle, whole object
    needle_force_N: np.ndarray  # force of the tissue on the needle, whole object (2,)
    needle_moment_Nmm: float  # its moment about the centre (CCW positive)
    newton_iterations: int
    constraint_violation_mm: float  # max | |x_i - O| - R | over the track
    turn_rad: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "theta_rad": self.theta_rad,
            "turn_rad": self.turn_rad,
            "centre_mm": self.centre_mm.tolist(),
            "tip_mm": self.tip_reference_mm.tolist(),
            "tip_deformed_mm": self.tip_deformed_mm.tolist(),
            "insertion_force_N": self.insertion_force_N,
            "needle_force_N": self.needle_force_N.tolist(),
            "needle_moment_Nmm": self.needle_moment_Nmm,
            "newton_iterations": self.newton_iterations,
            "constraint_violation_mm": self.constraint_violation_mm,
        }


@dataclass
class InsertionResult:
    scenario: Scenario
    plan: str
    steps: list[StepRecord]
    track_reference_mm: np.ndarray  # (m, 2) q_0 ... q_n
    track_deformed_mm: np.ndarray  # (m, 2) at the end
    exit_point_mm: np.ndarray  # reference (s*, H)
    exit_point_deformed_mm: np.ndarray
    desired_exit_mm: np.ndarray
    desired_exit_deformed_mm: np.ndarray
    exit_error_mm: float  # reference distance to the desired exit
    underbite_mm: float  # signed: > 0 when the exit falls short toward the entry
    exit_error_deformed_mm: float
    exit_theta_rad: float  # polar angle of the exit point about the final centre
    discretization: Discretization
    coefficients: list[np.ndarray]  # full RK coefficients (N, 2) after each step, step 0 = 0
    wall_time_s: float
    timing_s: dict[str, float]
    clamp_reaction_N: np.ndarray  # resultant force of the clamp on the tissue, whole object
    needle_force_on_tissue_N: np.ndarray  # resultant of friction, cutting, contact, whole object
    extra: dict[str, Any] = field(default_factory=dict)

    def displacement(self, points: np.ndarray, step: int = -1) -> np.ndarray:
        """u (n, 2) mm at reference points after ``step`` (default: the end)."""
        u, _ = self.discretization.evaluate(np.atleast_2d(points), self.coefficients[step])
        return u

    @property
    def centre_trajectory_mm(self) -> np.ndarray:
        return np.array([s.centre_mm for s in self.steps])

    def to_dict(self) -> dict[str, Any]:
        out = {
            "scenario": self.scenario.name,
            "scenario_file": self.scenario.source,
            "plan": self.plan,
            "exit_error_mm": self.exit_error_mm,
            "underbite_mm": self.underbite_mm,
            "exit_error_deformed_mm": self.exit_error_deformed_mm,
            "exit_point_mm": self.exit_point_mm.tolist(),
            "exit_point_deformed_mm": self.exit_point_deformed_mm.tolist(),
            "desired_exit_mm": self.desired_exit_mm.tolist(),
            "desired_exit_deformed_mm": self.desired_exit_deformed_mm.tolist(),
            "exit_theta_rad": self.exit_theta_rad,
            "n_steps": len(self.steps),
            "newton_iterations": int(sum(s.newton_iterations for s in self.steps)),
            "centre_trajectory_mm": self.centre_trajectory_mm.tolist(),
            "steps": [s.to_dict() for s in self.steps],
            "clamp_reaction_N": self.clamp_reaction_N.tolist(),
            "needle_force_on_tissue_N": self.needle_force_on_tissue_N.tolist(),
            "wall_time_s": self.wall_time_s,
            "timing_s": self.timing_s,
            "thickness_mm": self.scenario.tissue.thickness_mm,
        }
        out.update(self.extra)
        return out


class _Timer:
    def __init__(self):
        self.totals: dict[str, float] = {"assembly": 0.0, "linear_solve": 0.0, "lm": 0.0}

    def wrap(self, key: str, fn):
        def timed(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.totals[key] += time.perf_counter() - t
        return timed


class _TimedSolver:
    """A SparseSolver whose factorize/solve time is accumulated."""

    def __init__(self, solver: SparseSolver, timer: _Timer):
        self.factorize = timer.wrap("linear_solve", solver.factorize)
        self.solve = timer.wrap("linear_solve", solver.solve)


# ----------------------------------------------------------------- the model
class _Track:
    """Track points, their shape-function rows and the stiffness positions of their Hessians."""

    def __init__(self, disc: Discretization):
        self.disc = disc
        self.points = np.zeros((0, 2))
        self.rows = sp.csr_matrix((0, disc.n_free))
        self._pair_pos = np.zeros(0, dtype=np.int64)
        self._pair_i = np.zeros(0, dtype=np.int64)
        self._pair_p = np.zeros(0, dtype=np.int64)
        self._pair_q = np.zeros(0, dtype=np.int64)

    def add(self, point: np.ndarray) -> None:
        row = self.disc.reduce_rows(self.disc.shape.evaluate(point[None, :]).values)
        self.points = np.vstack([self.points, point])
        self.rows = sp.vstack([self.rows, row]).tocsr()
        dofs = (2 * row.indices[:, None] + np.arange(2)).ravel()
        p, q = np.meshgrid(dofs, dofs, indexing="ij")
        i = len(self.points) - 1
        self._pair_pos = np.concatenate([self._pair_pos, self.disc.locate(p.ravel(), q.ravel())])
        self._pair_i = np.concatenate([self._pair_i, np.full(p.size, i)])
        self._pair_p = np.concatenate([self._pair_p, p.ravel()])
        self._pair_q = np.concatenate([self._pair_q, q.ravel()])

    def snapshot(self) -> tuple:
        return (self.points, self.rows, self._pair_pos, self._pair_i, self._pair_p,
                self._pair_q)

    def restore(self, snap: tuple) -> None:
        (self.points, self.rows, self._pair_pos, self._pair_i, self._pair_p,
         self._pair_q) = snap

    def pop(self) -> None:
        """Drop the last track point."""
        i = len(self.points) - 1
        keep = self._pair_i != i
        self.points = self.points[:-1]
        self.rows = self.rows[:-1]
        self._pair_pos, self._pair_i = self._pair_pos[keep], self._pair_i[keep]
        self._pair_p, self._pair_q = self._pair_p[keep], self._pair_q[keep]

    def add_curvature(self, K: sp.csr_matrix, V: np.ndarray, weights: np.ndarray) -> None:
        """K += sum_i weights_i v_i v_i^T in place on K's fixed pattern (v_i = V[:, i])."""
        values = weights[self._pair_i] * V[self._pair_p, self._pair_i] * V[self._pair_q,
                                                                          self._pair_i]
        K.data += np.bincount(self._pair_pos, weights=values, minlength=K.nnz)


@dataclass(frozen=True)
class _TipLoad:
    """The cutting force spread around a tip point: f = magnitude * w (x) t(x_tip)."""

    spread: np.ndarray  # w on the free unknowns (n_free,)
    spread_full: np.ndarray  # w in the full space (N,), sums to 1
    point: int  # index of the tip in the track
    magnitude: float  # N per mm thickness

    def scaled(self, factor: float) -> _TipLoad:
        return _TipLoad(self.spread, self.spread_full, self.point, self.magnitude * factor)


@dataclass
class _State:
    d_free: np.ndarray  # (n_free, 2)
    multipliers: np.ndarray  # (m,)
    centre: np.ndarray
    forces: np.ndarray  # friction F_i per mm thickness (m,)
    tip_loads: tuple[_TipLoad, ...] = ()

    def needle_forces_on_tissue(self, ts) -> tuple[np.ndarray, np.ndarray]:
        """(per track point (m, 2), cutting (2,)) forces of the needle on the tissue, N/mm."""
        return (self.forces[:, None] * ts.tangent * self._turn - self.multipliers[:, None]
                * ts.normal,
                sum((tl.magnitude * self._turn * ts.tangent[tl.point] for tl in self.tip_loads),
                    np.zeros(2)))

    _turn: int = -1


#: A step that fails with its tip within this many breakthrough depths of the surface is
#: taken as the tear (the exit) rather than a failure.
TEAR_DEPTH_FACTOR = 4.0

#: Refined particles reach this far (mm) beyond the needle circle's lower half.
NEEDLE_ZONE_MARGIN_MM = 2.5


def needle_zones(scenario: Scenario) -> list[tuple[float, float, float, float]]:
    """Nested refinement rectangles around the bite, coarse to fine (for ``graded_particles``).

    The finest covers the lower half-disc of the needle circle plus a margin, where the
    track can go; each coarser level extends two of its own spacings further."""
    t, r = scenario.tissue, scenario.needle.radius_mm
    levels = int(round(math.log2(t.spacing_mm / t.needle_spacing_mm)))
    cx, H = scenario.bite.centre_x_mm, t.height_mm
    zones = []
    for level in range(1, levels + 1):
        grow = NEEDLE_ZONE_MARGIN_MM + sum(2 * t.spacing_mm / 2 ** (j - 1)
                                           for j in range(level + 1, levels + 1))
        zones.append((cx - r - grow, cx + r + grow, H - r - grow, H))
    return zones


def build_tissue(scenario: Scenario) -> RKPMModel:
    """The RKPM tissue of a scenario: graded particles (``spacing_mm`` far from the needle,
    ``needle_spacing_mm`` around the bite), the clamp, and the optional table support."""
    t = scenario.tissue
    particles, local = graded_particles(t.width_mm, t.height_mm, t.spacing_mm,
                                        needle_zones(scenario))
    model = RKPMModel(t.width_mm, t.height_mm, t.spacing_mm, t.lam_MPa, t.mu_MPa,
                      dilation_factor=t.dilation_factor, particles=particles,
                      particle_spacing=local, material=t.material)
    model.clamp_edge(t.clamped_edge)
    if t.supported_edge != "none":
        model.support_edge(t.supported_edge, t.support_stiffness_MPa_per_mm)
    return model


class InsertionSimulation:
    """Step-by-step insertion on one tissue; ``simulate`` runs it to the exit."""

    def __init__(self, scenario: Scenario, progress: Callable[[int, int, str], None] | None = None):
        self.created = time.perf_counter()  # wall_time_s counts the model's set-up too
        self.scenario = scenario
        self.progress = progress
        self.timer = _Timer()
        self.model = build_tissue(scenario)
        self.disc = self.model.discretization
        self.disc_assemble = self.timer.wrap("assembly", self.disc.assemble)
        self.solver = _TimedSolver(SparseSolver(symmetric=self.disc.symmetric), self.timer)
        n = scenario.needle
        self.radius = n.radius_mm
        self.step_angle = n.step_rad
        self.segment = n.radius_mm * n.step_rad  # IS
        self.turn = scenario.bite.turn_sign
        thickness = scenario.tissue.thickness_mm
        self.thickness = thickness
        self.friction = n.friction_N_per_mm / thickness  # N/mm per mm thickness
        self.cutting = n.cutting_force_N / thickness  # N per mm thickness
        self.settings = NewtonSettings(max_iterations=scenario.solver.max_newton_iterations,
                                       constraint_tol=scenario.solver.constraint_tol_mm)
        self.track = _Track(self.disc)
        self.centre0 = np.array([scenario.bite.centre_x_mm, scenario.tissue.height_mm])
        self.theta0 = 0.0 if self.turn < 0 else math.pi
        self.entry = np.array(scenario.entry_point_mm)
        self.track.add(self.entry)
        m0 = len(self.track.points)
        self.state = _State(np.zeros((self.disc.n_free, 2)), np.zeros(m0), self.centre0.copy(),
                            np.zeros(m0), (), self.turn)
        self.history: list[np.ndarray] = [self.state.d_free]
        self.steps_recorded: list[float] = []
        self.theta = self.theta0

    # ---------------------------------------------------------- evaluation
    def displacement_function(self, d_free: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        d_full = self.disc.expand(d_free)

        def displacement(points: np.ndarray) -> np.ndarray:
            u, _ = self.disc.evaluate(np.atleast_2d(points), d_full)
            return u
        return displacement

    # --------------------------------------------------------- equilibrium
    def _problem(self, centre: np.ndarray, forces: np.ndarray, tip_loads: tuple[_TipLoad, ...]):
        disc, track, turn, radius = self.disc, self.track, self.turn, self.radius
        force_scale = float(forces.sum()) + sum(tl.magnitude for tl in tip_loads)

        def linearize(x: np.ndarray, lam: np.ndarray, tangent: bool = True) -> Linearization:
            d_free = x.reshape(-1, 2)
            asm = self.disc_assemble(disc.expand(d_free), tangent)
            ts = track_state(track.rows, track.points, d_free, centre)
            residual = asm.internal_force.ravel() - ts.V @ (turn * forces) + ts.U @ lam
            cols, rows = [], []
            for tl in tip_loads:
                direction = turn * ts.tangent[tl.point]
                residual -= tl.magnitude * np.outer(tl.spread, direction).ravel()
                cols.append(np.outer(tl.spread, ts.normal[tl.point]).ravel())
                rows.append(turn * tl.magnitude / ts.rho[tl.point] * ts.V[:, tl.point])
            K = asm.stiffness
            if K is not None:
                track.add_curvature(K, ts.V, lam / ts.rho)
            return Linearization(
                residual=residual, stiffness=K, constraint_gradient=ts.U,
                constraint_value=ts.rho - radius,
                coupling=(turn * forces / ts.rho)[:, None] * ts.V.T,
                low_rank_columns=np.column_stack(cols) if cols else None,
                low_rank_rows=np.vstack(rows) if rows else None,
                force_scale=max(force_scale, 1e-12), invalid=inversion_message(asm))
        return linearize

    def solve_step(self, centre: np.ndarray, forces: np.ndarray, tip_load: _TipLoad,
                   guess: np.ndarray | None, where: str,
                   trial: bool = False) -> tuple[_State, int]:
        """Equilibrium with the current track, centre and forces, from the last state.

        ``trial``: a planner's trial centre: fewer Newton iterations and load-step halvings,
        so a centre the tissue cannot take is rejected quickly."""
        settings = self.settings if not trial else dataclasses.replace(
            self.settings, max_iterations=min(8, self.settings.max_iterations))
        min_increment = 1.0 / 8 if trial else 1.0 / 1024
        prev = self.state
        m = len(self.track.points)
        lam0 = np.concatenate([prev.multipliers, np.zeros(m - len(prev.multipliers))])
        f_prev = np.concatenate([prev.forces, np.zeros(m - len(prev.forces))])
        x_prev = prev.d_free.ravel()
        length = self.scenario.tissue.needle_spacing_mm
        iterations = 0

        def state(res) -> _State:
            return _State(res.x.reshape(-1, 2), res.multipliers, centre, forces, (tip_load,),
                          self.turn)

        if guess is not None:
            res = newton(self._problem(centre, forces, (tip_load,)), guess.ravel(), lam0,
                         settings, self.solver, length_scale=length)
            iterations += res.iterations
            if res.converged:
                return state(res), iterations

        def problem_at(s: float):
            loads = tuple(tl.scaled(1 - s) for tl in prev.tip_loads) + (tip_load.scaled(s),)
            return self._problem((1 - s) * prev.centre + s * centre, (1 - s) * f_prev + s * forces,
                                 loads)

        res = continuation(problem_at, x_prev, lam0, load_steps=2, settings=settings,
                           solver=self.solver, where=where, length_scale=length,
                           min_increment=min_increment)
        iterations += res.newton_iterations
        return state(res), iterations

    # ------------------------------------------------------------ new tip
    def find_new_tip(self, theta_new: float, base: np.ndarray | None = None,
                     segment: float | None = None, guess: np.ndarray | None = None) -> np.ndarray:
        """Eq. 10: the point at reference distance R |theta_new - theta| (or ``segment``) from
        the last tip (or ``base``) whose deformed position lies on the needle circle."""
        prev_tip = base if base is not None else (
            self.track.points[-1] if len(self.track.points) else self.entry)
        if guess is None:
            guess = initial_tip_guess(prev_tip, self.theta, theta_new, self.radius)
        d_full = self.disc.expand(self.state.d_free)
        centre = self.state.centre
        radius = self.radius
        if segment is None:
            segment = radius * abs(theta_new - self.theta)

        def residual(X):
            u, _ = self.disc.evaluate(X[None, :], d_full)
            return np.array([np.linalg.norm(X + u[0] - centre) - radius,
                             np.linalg.norm(X - prev_tip) - segment])

        def jacobian(X):
            u, F = self.disc.evaluate(X[None, :], d_full, gradients=True)
            rel = X + u[0] - centre
            d = X - prev_tip
            return np.vstack([rel @ F[0] / np.linalg.norm(rel), d / np.linalg.norm(d)])

        t = time.perf_counter()
        try:
            sol = least_squares(residual, guess, jac=jacobian, method="lm", xtol=1e-14,
                                ftol=1e-14, gtol=1e-14)
        except ValueError:  # the candidate left every particle's support: it is outside
            self.timer.totals["lm"] += time.perf_counter() - t
            return guess
        self.timer.totals["lm"] += time.perf_counter() - t
        if np.max(np.abs(sol.fun)) > 1e-8:
            raise ConvergenceError(
                f"{self.scenario.source}: step {len(self.track.points)}: new tip point "
                f"(eq. 10) not found by Levenberg-Marquardt, residual "
                f"{np.abs(sol.fun).max():.3e} mm")
        return sol.x

    # --------------------------------------------------------------- run
    def run(self, planner: Planner | None = None, max_steps: int | None = None) -> InsertionResult:
        t_start = self.created
        sc = self.scenario
        W, H = sc.tissue.width_mm, sc.tissue.height_mm
        expected_steps = int(math.ceil(math.pi / self.step_angle))
        limit = max_steps or 2 * expected_steps + 5
        steps: list[StepRecord] = []
        # Steps of step_rad until the next tip (eq. 10) lies beyond the top edge. The final
        # track point is where that last candidate segment meets the top edge: added and
        # constrained to the arc, it is exactly where the arc leaves the deformed surface.
        # Where the deformed surface meets the needle circle at a grazing angle (thin,
        # sagging objects) the track runs just under the surface and the exit point is
        # ill-conditioned: a small change of a parameter can move it by a fraction of a mm.
        # The tip breaks through when less than needle.breakthrough_mm of material is left
        # above it (the thin layer tears; SVK would otherwise fold it flat under the load).
        surface = H - sc.needle.breakthrough_mm
        n = 0
        while True:
            theta_new = self.theta + self.turn * self.step_angle
            tip = self.find_new_tip(theta_new)
            last = self.track.points[-1] if len(self.track.points) else self.entry
            if tip[1] >= surface:
                break
            if not (0.0 <= tip[0] <= W and tip[1] >= 0.0):
                raise ConvergenceError(
                    f"{sc.source}: step {n + 1}: the needle tip left the tissue through a side "
                    f"or the bottom at X = {tip.round(3).tolist()}")
            n += 1
            if n > limit:
                raise ConvergenceError(f"{sc.source}: the needle did not exit the tissue "
                                       f"within {limit} steps")
            try:
                steps.append(self._advance(n, tip, theta_new, planner))
            except ConvergenceError:
                # the thin layer over a tip this close to the surface folds: it tears (not at
                # the entry, where the layer over the first tip points is the wound itself)
                if n == 1 or H - tip[1] > TEAR_DEPTH_FACTOR * max(sc.needle.breakthrough_mm,
                                                                  0.05):
                    raise
                self._undo_failed_advance()
                break
            if self.progress:
                self.progress(min(n, expected_steps), expected_steps,
                              f"theta {theta_new:+.2f} rad")
        if not steps:
            raise ConvergenceError(f"{sc.source}: the needle left the tissue at the first step")
        # constraint points closer than this make the track constraints nearly dependent
        min_separation = 0.5 * sc.tissue.needle_spacing_mm
        # Creep: the tip advances toward the surface in sub-steps of min_separation / 2,
        # each replacing the last tip (whose segment grows), so the state in which the tip
        # meets the surface does not jump when a parameter changes the number of full steps.
        creep = 0.5 * min_separation
        while len(self.track.points) >= 2:
            base = self.track.points[-2]
            length = np.linalg.norm(last - base) + creep
            direction = (last - base) / np.linalg.norm(last - base)
            candidate = self.find_new_tip(self.theta, base=base, segment=length,
                                          guess=last + creep * direction)
            if candidate[1] >= surface or not 0.0 <= candidate[0] <= W:
                tip = candidate
                break
            saved = self._snapshot(steps)
            self._undo_last_step(steps)
            theta_new = self.theta + self.turn * length / self.radius
            try:
                steps.append(self._advance(len(steps) + 1, candidate, theta_new, planner))
            except ConvergenceError:
                self._restore(saved, steps)  # the layer tears here: keep the last tip
                tip = candidate
                break
            last = candidate
        n = len(steps)
        if tip[1] > last[1]:
            fraction = min(1.0, (H - last[1]) / (tip[1] - last[1]))
            exit_point = last + fraction * (tip - last)
        else:
            exit_point = last.copy()
        exit_point[1] = H
        # where the arc actually leaves the deformed surface, next to that point (so the
        # final constraint starts satisfied); on a grazing exit the arc may not cross
        # nearby, and the surface point above the tear is taken
        crossing = self.exit_crossing(near=float(exit_point[0]), window=2 * self.segment)
        if crossing is not None:
            exit_point[0] = crossing[0]
        if not 0.0 <= exit_point[0] <= W:
            raise ConvergenceError(f"{sc.source}: the needle reaches the top edge outside the "
                                   f"block at X = {exit_point[0]:.3f} mm")
        rel = exit_point + self.displacement_function(self.state.d_free)(
            exit_point[None, :])[0] - self.state.centre
        exit_theta = float(math.atan2(rel[1], rel[0]))
        saved = self._snapshot(steps)
        if np.linalg.norm(exit_point - last) < min_separation and len(steps) >= 1:
            # too close to the last tip for a constraint of its own: the tip moves there
            self._undo_last_step(steps)
            n -= 1
        try:
            steps.append(self._advance(n + 1, exit_point, exit_theta, planner, cutting=False))
            constrained = True
        except ConvergenceError:
            # the final equilibrium with the exit point on the arc fails (a torn, folded
            # layer): report the exit from the last equilibrium
            self._restore(saved, steps)
            constrained = False
        if self.progress:
            self.progress(expected_steps, expected_steps, "exit")
        return self._finish(steps, planner, time.perf_counter() - t_start, exit_point,
                            constrained)

    def _snapshot(self, steps: list[StepRecord]) -> tuple:
        return (self.track.snapshot(), list(self.history), list(steps),
                list(self.steps_recorded), self.state, self.theta,
                getattr(self, "_previous_state", None), getattr(self, "_previous_theta", None))

    def _restore(self, saved: tuple, steps: list[StepRecord]) -> None:
        track, history, old_steps, recorded, state, theta, prev_state, prev_theta = saved
        self.track.restore(track)
        self.history[:] = history
        steps[:] = old_steps
        self.steps_recorded[:] = recorded
        self.state, self.theta = state, theta
        self._previous_state, self._previous_theta = prev_state, prev_theta

    def _undo_failed_advance(self) -> None:
        """Remove a tip point whose equilibrium failed (the state was not updated)."""
        self.track.pop()

    def _undo_last_step(self, steps: list[StepRecord]) -> None:
        """Remove the last tip point and return to the state before it was added."""
        self.track.pop()
        self.history.pop()
        steps.pop()
        self.steps_recorded.pop()
        self.state = self._previous_state
        self.theta = self._previous_theta

    def _advance(self, n: int, tip: np.ndarray, theta_new: float,
                 planner: Planner | None, cutting: bool = True) -> StepRecord:
        """Add the tip point, let the planner move the centre, solve the equilibrium.

        ``cutting=False``: the tip has broken through the surface, no cutting force."""
        sc = self.scenario
        self.track.add(tip)
        forces = friction_magnitudes(self.track.points, self.friction)
        tip_load = self._tip_load(tip)
        if not cutting:
            tip_load = tip_load.scaled(0.0)
        guess = self._extrapolate()
        where = f"{sc.source}: insertion step {n}"
        cache: dict[tuple, tuple[_State, int]] = {}

        def solve_with_centre(centre, trial: bool = False):
            key = tuple(np.round(np.asarray(centre, dtype=float), 15))
            if key not in cache:
                # a planner's later trials start from the previous trial's solution
                start = cache[next(reversed(cache))][0].d_free if cache else guess
                cache[key] = self.solve_step(np.asarray(centre, dtype=float), forces, tip_load,
                                             start, where, trial)
            return cache[key]

        centre = self.state.centre
        if planner is not None:
            solve_with_centre(centre)  # the planner's first sample, with the full settings
            ctx = PlannerContext(
                step=n, theta_rad=theta_new, initial_centre_mm=self.centre0.copy(),
                previous_centre_mm=self.state.centre.copy(),
                desired_exit_mm=np.array(sc.desired_exit_mm), tip_reference_mm=tip.copy(),
                displacement=self.displacement_function(self.state.d_free),
                solve_with_centre=lambda c: self.displacement_function(
                    solve_with_centre(c, trial=True)[0].d_free))
            centre = np.asarray(planner.next_centre(ctx), dtype=float)
            if centre.shape != (2,) or not np.all(np.isfinite(centre)):
                raise ConvergenceError(f"{where}: planner {planner.name!r} returned an invalid "
                                       f"centre {centre!r}")
        new_state, iterations = solve_with_centre(centre)
        self._previous_state, self._previous_theta = self.state, self.theta
        self.state = new_state
        self.theta = theta_new
        self.history.append(new_state.d_free)
        return self._record(n, theta_new, iterations)

    def _tip_load(self, tip: np.ndarray) -> _TipLoad:
        t = self.scenario.tissue
        pts, weights = tip_load_points(tip, self.scenario.needle.cutting_radius_mm, t.width_mm,
                                       t.height_mm)
        spread_full = self.disc.shape.evaluate(pts).values.T @ weights
        spread = self.disc.reduce(np.column_stack([spread_full, spread_full]))[:, 0]
        return _TipLoad(spread, spread_full, len(self.track.points) - 1, self.cutting)

    def _extrapolate(self) -> np.ndarray | None:
        if len(self.history) < 2:
            return self.history[-1]
        return 2.0 * self.history[-1] - self.history[-2]

    def _record(self, n: int, theta: float, iterations: int) -> StepRecord:
        st = self.state
        ts = track_state(self.track.rows, self.track.points, st.d_free, st.centre)
        on_track, cutting = st.needle_forces_on_tissue(ts)
        on_needle = -on_track * self.thickness
        on_needle[-1] -= cutting * self.thickness  # the cutting reaction acts at the tip
        arm = ts.deformed - st.centre
        moment = float(np.sum(arm[:, 0] * on_needle[:, 1] - arm[:, 1] * on_needle[:, 0]))
        tip_angle = float(math.atan2(arm[-1, 1], arm[-1, 0]))
        if self.steps_recorded:  # continuous angle (no jump across +-pi) ...
            previous = self.steps_recorded[-1]
            tip_angle += 2 * math.pi * round((previous - tip_angle) / (2 * math.pi))
            # ... that never turns back: the exit point can lie a little behind the last tip
            # on the circle (the surface tents over the tip), but the needle does not return
            if self.turn * (tip_angle - previous) < 0:
                tip_angle = previous
        self.steps_recorded.append(tip_angle)
        return StepRecord(
            step=n, theta_rad=tip_angle, turn_rad=theta, centre_mm=st.centre.copy(),
            tip_reference_mm=self.track.points[-1].copy(), tip_deformed_mm=ts.deformed[-1].copy(),
            insertion_force_N=float((st.forces.sum() + sum(tl.magnitude for tl in st.tip_loads))
                                    * self.thickness),
            needle_force_N=on_needle.sum(axis=0), needle_moment_Nmm=moment,
            newton_iterations=iterations,
            constraint_violation_mm=float(np.max(np.abs(ts.rho - self.radius))))

    def exit_crossing(self, near: float | None = None,
                      window: float | None = None) -> tuple[float, np.ndarray] | None:
        """Reference abscissa s* of a top-edge point where the needle circle crosses the
        deformed surface, and its deformed position.

        Without ``near``: the first crossing from the centre toward the exit side. With it:
        the crossing closest to ``near`` within ``near +- window`` mm, or None if none.
        """
        sc = self.scenario
        H, W = sc.tissue.height_mm, sc.tissue.width_mm
        centre = self.state.centre
        disp = self.displacement_function(self.state.d_free)

        def gap(s):
            p = np.column_stack([np.atleast_1d(s), np.full(np.size(s), H)])
            return np.linalg.norm(p + disp(p) - centre, axis=1) - self.radius

        if near is None:
            cx = sc.bite.centre_x_mm
            # scan from the centre (inside the circle) toward the exit side, past the exit
            end = min(max(cx + self.turn * 2.5 * self.radius, 0.0), W)
            s_grid = np.linspace(cx, end, 401)
        else:
            s_grid = np.linspace(max(near - window, 0.0), min(near + window, W), 201)
        g = gap(s_grid)
        crossings = np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:]))
        if near is None:
            crossings = crossings[g[crossings] < 0]
        if len(crossings) == 0:
            if near is not None:
                return None
            raise ConvergenceError(f"{sc.source}: the needle circle does not cross the deformed "
                                   "top surface on the exit side")
        roots = [brentq(lambda s: gap(s)[0], s_grid[k], s_grid[k + 1], xtol=1e-13, rtol=1e-14)
                 for k in crossings]
        s_star = roots[0] if near is None else min(roots, key=lambda r: abs(r - near))
        point = np.array([s_star, H])
        return s_star, point + disp(point[None, :])[0]

    def _finish(self, steps, planner, wall, exit_point: np.ndarray,
                constrained: bool) -> InsertionResult:
        sc = self.scenario
        exit_ref = np.asarray(exit_point, dtype=float).copy()
        s_star = float(exit_ref[0])
        # independent check: the arc's crossing of the deformed top surface next to the exit
        check = self.exit_crossing(near=s_star, window=2 * self.segment)
        s_check = check[0] if check is not None else math.nan
        exit_deformed = exit_ref + self.displacement_function(self.state.d_free)(
            exit_ref[None, :])[0]
        desired = np.array(sc.desired_exit_mm)
        disp = self.displacement_function(self.state.d_free)
        desired_def = desired + disp(desired[None, :])[0]
        entry_side = -self.turn  # +1: entry lies at larger x than the exit
        underbite = float((s_star - desired[0]) * entry_side)
        rel = exit_deformed - self.state.centre
        st = self.state
        ts = track_state(self.track.rows, self.track.points, st.d_free, st.centre)
        on_track, cutting = st.needle_forces_on_tissue(ts)
        on_tissue = (on_track.sum(axis=0) + cutting) * self.thickness
        d_full = self.disc.expand(st.d_free)
        f_int = self.disc.internal_force_full(d_full)
        # full-space external force of the needle, for the clamp reaction
        full_rows = self.disc.shape.evaluate(self.track.points).values
        f_needle = full_rows.T @ on_track
        for tl in st.tip_loads:
            f_needle += np.outer(tl.spread_full, tl.magnitude * self.turn * ts.tangent[tl.point])
        _, reactions = self.disc.support_reactions(d_full, f_int - f_needle)
        timing = dict(self.timer.totals)
        timing["other"] = max(0.0, wall - sum(timing.values()))
        return InsertionResult(
            scenario=sc, plan=getattr(planner, "name", "none") if planner else "none",
            steps=steps, track_reference_mm=self.track.points.copy(),
            track_deformed_mm=ts.deformed.copy(), exit_point_mm=exit_ref,
            exit_point_deformed_mm=exit_deformed, desired_exit_mm=desired,
            desired_exit_deformed_mm=desired_def,
            exit_error_mm=float(abs(s_star - desired[0])), underbite_mm=underbite,
            exit_error_deformed_mm=float(np.linalg.norm(exit_deformed - desired_def)),
            exit_theta_rad=float(math.atan2(rel[1], rel[0])), discretization=self.disc,
            coefficients=[self.disc.expand(d) for d in self.history], wall_time_s=wall,
            timing_s=timing, clamp_reaction_N=reactions.sum(axis=0) * self.thickness,
            needle_force_on_tissue_N=on_tissue,
            extra={"exit_crossing_check_mm": abs(s_check - s_star) if check else -1.0,
                   "exit_on_arc": constrained})


def simulate(scenario: Scenario, planner: Planner | None = None,
             progress: Callable[[int, int, str], None] | None = None) -> InsertionResult:
    """Run the insertion of ``scenario`` to the exit; ``planner`` moves the centre (None: fixed).

    Raises ``ConvergenceError`` (naming the step and the residual) if an equilibrium or a
    new tip point cannot be found.
    """
    return InsertionSimulation(scenario, progress).run(planner)
