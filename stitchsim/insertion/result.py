"""Typed results of an insertion: per-step records, the displacement field, the plan report.

Units: mm, N (whole object: the 2D model's per-mm-of-thickness forces times
``tissue.thickness_mm``), rad. A result never holds NaN.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from stitchsim.needle_path import NeedlePath
from stitchsim.rkpm.shape import RKShapeFunctions
from stitchsim.scenario import Scenario, physics_digest


@dataclass
class StepRecord:
    """One insertion step.

    ``theta_rad`` and ``turn_rad`` differ by how far the tissue has moved along the needle.
    The fields with a comment next to them are documented there; the others:

    Attributes:
        step: the step's number, 1, 2, ...
        theta_rad: the needle's pose angle: the polar angle (rad, CCW from +x, about the
            centre) of the deformed tip point, i.e. where the needle tip is, what a robot
            commands.
        turn_rad: the rotation count theta_0 + turn_sign * (cut length so far) / R that
            sets the track growth (eq. 10), rad.
        centre_mm: (2,) float, the needle centre O, mm.
        tip_reference_mm: (2,) float, the tip's reference point, mm.
        tip_deformed_mm: (2,) float, its deformed position, mm.
        newton_iterations: Newton iterations of the step's equilibrium.
    """

    step: int
    theta_rad: float
    turn_rad: float
    centre_mm: np.ndarray
    tip_reference_mm: np.ndarray
    tip_deformed_mm: np.ndarray
    insertion_force_N: float  # friction + cutting along the needle, whole object
    needle_force_N: np.ndarray  # force of the tissue on the needle, whole object (2,)
    needle_moment_Nmm: float  # its moment about the centre (CCW positive)
    newton_iterations: int
    constraint_violation_mm: float  # max | |x_i - O| - R | over the track
    #: force of the grasper's jaws on the tissue, whole object (2,) N; zero without a grasp
    grasp_force_N: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    #: the jaws' centre at this step (deformed, tissue plane, mm); None without a grasp
    grasp_centre_mm: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        """The record as JSON values (arrays as lists; no grasp centre without a grasp)."""
        return {
            "step": self.step,
            "theta_rad": self.theta_rad,
            "turn_rad": self.turn_rad,
            "centre_mm": self.centre_mm.tolist(),
            "tip_reference_mm": self.tip_reference_mm.tolist(),
            "tip_deformed_mm": self.tip_deformed_mm.tolist(),
            "insertion_force_N": self.insertion_force_N,
            "needle_force_N": self.needle_force_N.tolist(),
            "needle_moment_Nmm": self.needle_moment_Nmm,
            "newton_iterations": self.newton_iterations,
            "constraint_violation_mm": self.constraint_violation_mm,
            "grasp_force_N": self.grasp_force_N.tolist(),
            **({} if self.grasp_centre_mm is None else
               {"grasp_centre_mm": self.grasp_centre_mm.tolist()}),
        }

    @classmethod
    def from_dict(cls, s: dict[str, Any]) -> StepRecord:
        """The record of ``to_dict``'s values (a missing grasp force: zero)."""
        return cls(step=int(s["step"]), theta_rad=float(s["theta_rad"]),
                   turn_rad=float(s["turn_rad"]), centre_mm=np.array(s["centre_mm"]),
                   tip_reference_mm=np.array(s["tip_reference_mm"]),
                   tip_deformed_mm=np.array(s["tip_deformed_mm"]),
                   insertion_force_N=float(s["insertion_force_N"]),
                   needle_force_N=np.array(s["needle_force_N"]),
                   needle_moment_Nmm=float(s["needle_moment_Nmm"]),
                   newton_iterations=int(s["newton_iterations"]),
                   constraint_violation_mm=float(s["constraint_violation_mm"]),
                   grasp_force_N=np.array(s.get("grasp_force_N", [0.0, 0.0]), dtype=float),
                   grasp_centre_mm=None if s.get("grasp_centre_mm") is None
                   else np.array(s["grasp_centre_mm"], dtype=float))


class DisplacementField:
    """u(X, step): the tissue's displacement (mm) at reference points X after each step.

    u(X) = sum_I Psi_I(X) d_I with the RK shape functions Psi_I of the particles and the
    full coefficients d (step 0: the undeformed tissue). Evaluating it needs only the
    particles and their kernel dilations, not the tissue model (no quadrature, no
    stiffness), so a stored result loads without rebuilding the model.

    Args:
        particles: (N, 2) float, reference coordinates, mm.
        dilation: (N,) float, kernel half-widths, mm.
        coefficients: (steps + 1, N, 2) float full coefficients d per step, mm (or a list of
            (N, 2) arrays).

    Raises:
        ValueError: the coefficients do not match the particles.
    """

    def __init__(self, particles: np.ndarray, dilation: np.ndarray,
                 coefficients: list[np.ndarray] | np.ndarray):
        self.particles = np.asarray(particles, dtype=float)
        self.dilation = np.asarray(dilation, dtype=float)
        self.coefficients = np.asarray(coefficients, dtype=float)  # (steps + 1, N, 2)
        if self.coefficients.shape[1:] != (len(self.particles), 2):
            raise ValueError("coefficients do not match the particles")
        self._shape: RKShapeFunctions | None = None

    @property
    def shape(self) -> RKShapeFunctions:
        """The particles' RK shape functions, built on first use."""
        if self._shape is None:
            self._shape = RKShapeFunctions(self.particles, self.dilation)
        return self._shape

    @property
    def n_steps(self) -> int:
        """Steps after step 0."""
        return len(self.coefficients) - 1

    def displacement(self, points: np.ndarray, step: int = -1) -> np.ndarray:
        """The displacement at reference points after a step.

        Args:
            points: (n, 2) or (2,) float, reference points, mm.
            step: the step (0: undeformed; -1, the default: the end).

        Returns:
            (n, 2) float u, mm.
        """
        values = self.shape.evaluate(np.atleast_2d(np.asarray(points, dtype=float))).values
        return values @ self.coefficients[step]

    def displacement_all_steps(self, points: np.ndarray) -> np.ndarray:
        """The displacement at reference points after every step, in one evaluation.

        Args:
            points: (n, 2) or (2,) float, reference points, mm.

        Returns:
            (steps + 1, n, 2) float u, mm, step 0 first.
        """
        values = self.shape.evaluate(np.atleast_2d(np.asarray(points, dtype=float))).values
        n_particles = len(self.particles)
        stacked = np.moveaxis(self.coefficients, 0, 1).reshape(n_particles, -1)
        u = values @ stacked  # (n, (steps + 1) * 2)
        return np.moveaxis(u.reshape(len(u), -1, 2), 1, 0)


@dataclass(frozen=True)
class TissueLoad:
    """What an insertion does to the tissue, over all its steps.

    Attributes:
        peak_displacement_mm: the largest displacement at the particles, mm.
        max_principal_stretch: the largest principal stretch (sqrt of the largest
            eigenvalue of C = F^T F over the integration cells), dimensionless.
        min_jacobian: the smallest det F over the integration cells, dimensionless.
        peak_needle_force_N: the peak needle force (magnitude, whole object), N.
        peak_grasp_force_N: the peak grasp force (magnitude, whole object), N.
        min_subcell_jacobian: the smallest det F over the stabilisation's sub-cells (the
            integration evaluates F once per cell, so a cell with det F > 0 may fold
            inside), dimensionless. None: not evaluated (a result stored before it was).
        min_subcell_jacobian_at_mm: where it is: the cell's particle X, mm.
        min_subcell_jacobian_step: after which step.
    """

    peak_displacement_mm: float
    max_principal_stretch: float
    min_jacobian: float
    peak_needle_force_N: float
    peak_grasp_force_N: float
    min_subcell_jacobian: float | None = None
    min_subcell_jacobian_at_mm: tuple[float, float] | None = None
    min_subcell_jacobian_step: int | None = None

    @property
    def folds(self) -> bool:
        """Whether the material folds somewhere inside a cell (sub-cell det F <= 0)."""
        return self.min_subcell_jacobian is not None and self.min_subcell_jacobian <= 0.0

    def fold_message(self) -> str:
        """One line on where the material folds, empty where it does not."""
        if not self.folds:
            return ""
        x, y = self.min_subcell_jacobian_at_mm
        return (f"the material folds inside an integration cell (sub-cell det F = "
                f"{self.min_subcell_jacobian:.3g} near X = ({x:.3g}, {y:.3g}) mm after step "
                f"{self.min_subcell_jacobian_step}) although every cell's det F is "
                f"{'positive' if self.min_jacobian > 0 else 'not'}: the state is not physical")

    def to_dict(self) -> dict[str, Any]:
        """The load as JSON values."""
        out = dataclasses.asdict(self)
        if self.min_subcell_jacobian_at_mm is not None:
            out["min_subcell_jacobian_at_mm"] = list(self.min_subcell_jacobian_at_mm)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TissueLoad:
        """The load of ``to_dict``'s values (the sub-cell fields may be missing)."""
        at = data.get("min_subcell_jacobian_at_mm")
        step = data.get("min_subcell_jacobian_step")
        sub = data.get("min_subcell_jacobian")
        return cls(*(float(data[f.name]) for f in dataclasses.fields(cls)[:5]),
                   min_subcell_jacobian=None if sub is None else float(sub),
                   min_subcell_jacobian_at_mm=None if at is None else (float(at[0]),
                                                                       float(at[1])),
                   min_subcell_jacobian_step=None if step is None else int(step))


@dataclass(frozen=True)
class PlanReport:
    """What a planner did and whether its plan met its tolerance (``None`` fields: n/a).

    The fields with a comment next to them are documented there; the others:

    Attributes:
        plan: the planner's name.
        converged: whether ``error_mm`` is within ``tol_mm``.
        tol_mm: the plan's tolerance, mm.
        error_mm: the exit error on the model the plan was computed (open-loop, iterative)
            or servoed (closed-loop) on, mm.
    """

    plan: str
    converged: bool | None = None
    tol_mm: float | None = None
    error_mm: float | None = None
    #: how far the needle circle missed the desired exit point: at the last step, most, where
    aim_miss_last_mm: float | None = None
    aim_miss_max_mm: float | None = None
    aim_miss_max_step: int | None = None
    #: closed loop: marker measurements, and their noise (std, mm)
    closed_loop_measurements: int | None = None
    measurement_noise_mm: float | None = None
    #: iterative shooting: exit error and target offset per run, why it stopped early
    iterative_errors_mm: list[float] | None = None
    iterative_offsets_mm: list[float] | None = None
    iterative_stopped: str | None = None
    #: a plan executed on another (true) tissue: the plan's error on its own model
    nominal_exit_error_mm: float | None = None
    nominal_scenario: str | None = None
    true_tissue: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON keys: ``plan_converged``, ``plan_tol_mm``, ``plan_error_mm`` and the other
        fields by name; fields that do not apply are left out."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None or f.name == "plan":
                continue
            key = f"plan_{f.name}" if f.name in ("converged", "tol_mm", "error_mm") else f.name
            out[key] = value
        return out

    @classmethod
    def from_dict(cls, plan: str, data: dict[str, Any]) -> PlanReport:
        """The report of planner ``plan`` from a result's JSON keys (``to_dict``; other keys
        are ignored)."""
        names = {f.name for f in dataclasses.fields(cls)}
        values = {}
        for key, value in data.items():
            name = key[len("plan_"):] if key in ("plan_converged", "plan_tol_mm",
                                                 "plan_error_mm") else key
            if name in names and name != "plan":
                values[name] = value
        return cls(plan=plan, **values)


def over_force_limit(grasp: Any, force_N: float | None) -> str | None:
    """Why a plan with a grasp and its peak grasp force is not acceptable.

    Args:
        grasp: a ``GraspSpec`` (its ``force_limit_N``, N) or None.
        force_N: the peak grasp force, whole object, N; None: not known.

    Returns:
        The line naming the force limit, or None (within ``grasp.force_limit_N``, or no
        grasp or force).
    """
    if grasp is None or force_N is None or force_N <= grasp.force_limit_N:
        return None
    return f"grasp force {force_N:.3f} N over the force limit {grasp.force_limit_N:g} N"


#: What ends an insertion that gives a result: the tip reached the surface ("exit"), the
#: layer over it tore ("tear"), or a solve near the surface failed and the exit is reported
#: from the last equilibrium ("numerical_failure"). Runs that give no result end as
#: "left_tissue", "exit_not_reached" (``InsertionEnded``) or "numerical_failure" (a
#: ``ConvergenceError``): ``END_REASONS`` are all of them, the keys of every study count.
RESULT_END_REASONS = ("exit", "tear", "numerical_failure")
END_REASONS = ("exit", "tear", "left_tissue", "exit_not_reached", "numerical_failure")


def count_ends(reasons: Iterable[str | None]) -> dict[str, int]:
    """How many runs ended each way.

    Args:
        reasons: one end per run; None (a run that never started: not an insertion end)
            is not counted.

    Returns:
        Every one of ``END_REASONS`` as a key, with its count (0 where none did).

    Raises:
        ValueError: a reason that is not one of ``END_REASONS``.
    """
    reasons = [r for r in reasons if r is not None]
    unknown = sorted(set(reasons) - set(END_REASONS))
    if unknown:
        raise ValueError(f"end reasons must be among {END_REASONS}, got {unknown}")
    return {end: reasons.count(end) for end in END_REASONS}


@dataclass(frozen=True)
class InsertionResult:
    """The result of one insertion (``simulate``, ``execute``): exit, steps, forces, field.

    Forces are whole-object (N). The fields with a comment next to them are documented
    there; the others:

    Attributes:
        scenario: the scenario the insertion ran on.
        plan: the driver's name ("none", a planner's, "path", ...).
        steps: one ``StepRecord`` per accepted step, in order.
        exit_point_deformed_mm: (2,) float, the exit point's deformed position as the
            needle holds it (on its arc; ``NeedleTissue.held_displacement``), mm.
        desired_exit_mm: (2,) float, the desired exit point (reference, on the top
            surface), mm.
        desired_exit_deformed_mm: (2,) float, its deformed position at the end, mm.
        exit_error_deformed_mm: the distance between the deformed exit point and the
            deformed desired exit, mm.
        displacement_field: u(X, step) (``DisplacementField``).
        wall_time_s: wall time of the insertion, the model's set-up included, s.
        timing_s: seconds per phase (``Timer`` phases and "other"), s.
        report: what the planner did (None: no planner report).
        tissue_load: what the insertion did to the tissue (None: not evaluated).
    """

    scenario: Scenario
    plan: str
    steps: list[StepRecord]
    path: NeedlePath  # the poses the needle went through (what a robot executes)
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
    displacement_field: DisplacementField
    wall_time_s: float
    timing_s: dict[str, float]
    clamp_reaction_N: np.ndarray  # resultant force of the clamp on the tissue, whole object
    needle_force_on_tissue_N: np.ndarray  # resultant of friction, cutting, contact, whole object
    #: |s* - s_check|: the exit abscissa against an independent crossing search; -1: none
    exit_crossing_check_mm: float = -1.0
    #: whether the final equilibrium holds the exit point on the needle arc
    exit_on_arc: bool = True
    #: the largest miss (rad) of a commanded needle angle (pose-driven execution), else 0
    pose_miss_max_rad: float = 0.0
    report: PlanReport | None = None
    #: force of the grasper on the tissue at the end, whole object (2,) N; zero: no grasp
    grasp_force_on_tissue_N: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(2))
    tissue_load: TissueLoad | None = None
    #: what ended the insertion (one of ``END_REASONS`` that a result can carry: "exit",
    #: "tear" or "numerical_failure") and, unless "exit", why in words
    end_reason: str = "exit"
    end_message: str = ""

    @property
    def force_limit_exceeded(self) -> str | None:
        """The line naming the grasp force limit where the insertion's peak grasp force is
        over it (a plan that does so never meets its tolerance), else None."""
        load = self.tissue_load
        return over_force_limit(self.scenario.grasp,
                                None if load is None else load.peak_grasp_force_N)

    def displacement(self, points: np.ndarray, step: int = -1) -> np.ndarray:
        """The displacement at reference points after a step.

        Args:
            points: (n, 2) or (2,) float, reference points, mm.
            step: the step (0: undeformed; -1, the default: the end).

        Returns:
            (n, 2) float u, mm.
        """
        return self.displacement_field.displacement(points, step)

    @property
    def centre_trajectory_mm(self) -> np.ndarray:
        """(steps, 2) float, the needle centre at each step, mm."""
        return np.array([s.centre_mm for s in self.steps])

    @property
    def track_depth_mm(self) -> float:
        """How deep the track runs under the top surface: max_i (H - Y_i) over the track's
        reference points (mm). An unplanned bite in a held block reaches about the needle
        radius; a track only a small fraction of it deep meets the surface at a grazing
        angle, where the exit point is ill-conditioned (a small change of the track's depth
        moves it by millimetres)."""
        height = self.scenario.tissue.height_mm
        return float(np.max(height - self.track_reference_mm[:, 1], initial=0.0))

    @property
    def entry_displacement_mm(self) -> float:
        """How far the entry (the track's first point) has moved as the needle holds it,
        mm: |u(q_0)| of its material point, or of its mean over the hold's bump
        (``NeedleSpec.entry_radius_mm``). Held at one material point, the entry is a point
        constraint, which has no limit as the particles refine in 2D; held over a radius
        the particles do not resolve, it moves with them too: its displacement is the
        model's sign that a finer needle zone changes the state next to it (``stitchsim
        converge --refine needle-zone``)."""
        return float(np.linalg.norm(self.track_deformed_mm[0] - self.track_reference_mm[0]))

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON values (the displacement field is not among them), with the
        plan report's keys."""
        out = {
            "scenario": self.scenario.name,
            "scenario_sha256": physics_digest(self.scenario),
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
            "track_depth_mm": self.track_depth_mm,
            "entry_displacement_mm": self.entry_displacement_mm,
            "n_steps": len(self.steps),
            "newton_iterations": int(sum(s.newton_iterations for s in self.steps)),
            "centre_trajectory_mm": self.centre_trajectory_mm.tolist(),
            "steps": [s.to_dict() for s in self.steps],
            "path": self.path.to_dict(),
            "clamp_reaction_N": self.clamp_reaction_N.tolist(),
            "needle_force_on_tissue_N": self.needle_force_on_tissue_N.tolist(),
            "wall_time_s": self.wall_time_s,
            "timing_s": self.timing_s,
            "thickness_mm": self.scenario.tissue.thickness_mm,
            "exit_crossing_check_mm": self.exit_crossing_check_mm,
            "exit_on_arc": self.exit_on_arc,
            "pose_miss_max_rad": self.pose_miss_max_rad,
            "grasp_force_on_tissue_N": self.grasp_force_on_tissue_N.tolist(),
            "tissue_load": None if self.tissue_load is None else self.tissue_load.to_dict(),
            "end_reason": self.end_reason,
            "end_message": self.end_message,
        }
        if self.report is not None:
            out.update(self.report.to_dict())
        return out


