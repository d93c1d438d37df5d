"""From the final insertion state to the ``InsertionResult``: the exit point and error,
forces, the clamp reaction and the displacement field."""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp
from scipy.optimize import brentq

from stitchsim.errors import ConvergenceError
from stitchsim.insertion.grasp import Grasp
from stitchsim.insertion.problem import NeedleTissue, NeedleTrack
from stitchsim.insertion.result import DisplacementField, InsertionResult, PlanReport, TissueLoad
from stitchsim.insertion.state import InsertionState
from stitchsim.needle_path import NeedlePath


def needle_track(tissue: NeedleTissue, state: InsertionState) -> NeedleTrack:
    """The needle-track constraint set of ``state`` (its track, centre, friction and
    cutting loads)."""
    return NeedleTrack(state.track, state.centre, tissue.radius, tissue.turn, state.forces,
                       state.tip_loads)


def exit_crossing(tissue: NeedleTissue, state: InsertionState, near: float | None = None,
                  window: float | None = None) -> tuple[float, np.ndarray] | None:
    """Reference abscissa s* of a top-edge point where the needle circle crosses the
    deformed surface of ``state``, and its deformed position: the surface as the needle
    holds it (``NeedleTissue.held_displacement``: over the wire's radius, or at material
    points).

    Args:
        tissue: the tissue and needle.
        state: the equilibrium whose deformed surface is searched.
        near: x to search around, mm; None: the first crossing from the centre toward the
            exit side.
        window: with ``near``, the half-width of the search interval, mm.

    Returns:
        (s*, mm; the crossing's deformed position, (2,) float, mm). With ``near``: the
        crossing closest to ``near`` within ``near +- window`` mm, or None if none.

    Raises:
        ConvergenceError: without ``near``, the needle circle does not cross the deformed
            top surface on the exit side.
    """
    sc = tissue.scenario
    H, W = sc.tissue.height_mm, sc.tissue.width_mm
    centre = state.centre
    disp = tissue.held_displacement(state.d_free)

    def gap(s):
        p = np.column_stack([np.atleast_1d(s), np.full(np.size(s), H)])
        return np.linalg.norm(p + disp(p) - centre, axis=1) - tissue.radius

    if near is None:
        cx = sc.bite.centre_x_mm
        # scan from the centre (inside the circle) toward the exit side, past the exit
        end = min(max(cx + tissue.turn * 2.5 * tissue.radius, 0.0), W)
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


def tissue_load(tissue: NeedleTissue, state: InsertionState) -> TissueLoad:
    """What the insertion did to the tissue over all its steps.

    Args:
        tissue: the tissue.
        state: the final state (its ``history`` of coefficients and its records).

    Returns:
        The ``TissueLoad`` (forces whole object, N).
    """
    disc = tissue.disc
    values = disc.shape.evaluate(disc.particles).values
    # every step at once: d (N, 2 S), the steps' components side by side
    d_all = np.hstack([disc.expand(d_free) for d_free in state.history])
    u = values @ d_all
    peak_u = max(0.0, float(np.max(np.hypot(u[:, 0::2], u[:, 1::2]))))
    gx, gy = disc._grad_trial  # F = I + grad u per cell and step
    dx, dy = gx @ d_all, gy @ d_all
    f11, f21, f12, f22 = 1.0 + dx[:, 0::2], dx[:, 1::2], dy[:, 0::2], 1.0 + dy[:, 1::2]
    # C = F^T F (2 x 2, symmetric): largest eigenvalue in closed form
    c11, c22, c12 = f11**2 + f21**2, f12**2 + f22**2, f11 * f12 + f21 * f22
    lam_max = 0.5 * (c11 + c22) + np.hypot(0.5 * (c11 - c22), c12)
    stretch = max(1.0, float(np.sqrt(np.max(lam_max))))
    jacobian = min(1.0, float(np.min(f11 * f22 - f12 * f21)))
    forces = [np.linalg.norm(r.needle_force_N) for r in state.records]
    grasp = [np.linalg.norm(r.grasp_force_N) for r in state.records]
    sub_jacobian, at, step = disc.smallest_subcell_jacobian(d_all)
    return TissueLoad(peak_u, stretch, jacobian, float(max(forces, default=0.0)),
                      float(max(grasp, default=0.0)), min(1.0, sub_jacobian),
                      (float(at[0]), float(at[1])), step)


def _held_rows(tissue: NeedleTissue, points: np.ndarray, radius_mm: float) -> sp.csr_matrix:
    """The full-space shape-function rows of track points as the needle holds them: their
    own rows, or the means of the rows over their bumps of ``radius_mm``."""
    if radius_mm <= 0:
        return tissue.disc.shape.evaluate(points).values
    bumps = tissue.bump_means(points, radius_mm)
    return bumps.matrix() @ tissue.disc.shape.evaluate(bumps.points).values


def summarise(tissue: NeedleTissue, state: InsertionState, exit_point: np.ndarray,
              constrained: bool, path: NeedlePath, plan: str, started: float,
              report: PlanReport | None = None, pose_miss_max_rad: float = 0.0,
              grasp: Grasp | None = None, end_reason: str = "exit",
              end_message: str = "") -> InsertionResult:
    """The result of an insertion that ended in ``state`` with the tip leaving the surface at
    the reference point ``exit_point``.

    Args:
        tissue: the tissue, needle constants and timer.
        state: the final state.
        exit_point: (2,) float, the exit point (reference, y = H), mm.
        constrained: the final equilibrium holds it on the arc.
        path: the poses the needle went through.
        plan: the driver's name.
        started: ``time.perf_counter()`` when the tissue model's set-up began, s.
        report: the planner's report, or None.
        pose_miss_max_rad: the largest miss of a commanded needle angle, rad.
        grasp: the held material (counter-traction), whose multipliers follow the track's;
            None: no grasp.
        end_reason: what ended the insertion (``RESULT_END_REASONS``).
        end_message: why, in words ("" for "exit").

    Returns:
        The ``InsertionResult`` (forces whole object, N).
    """
    sc = tissue.scenario
    exit_ref = np.asarray(exit_point, dtype=float).copy()
    s_star = float(exit_ref[0])
    # independent check: the arc's crossing of the deformed top surface next to the exit
    check = exit_crossing(tissue, state, near=s_star, window=2 * tissue.segment)
    s_check = check[0] if check is not None else math.nan
    disp = tissue.displacement_function(state.d_free)
    exit_deformed = exit_ref + tissue.held_displacement(state.d_free)(exit_ref[None, :])[0]
    desired = np.array(sc.desired_exit_mm)
    desired_def = desired + disp(desired[None, :])[0]
    entry_side = -tissue.turn  # +1: entry lies at larger x than the exit
    underbite = float((s_star - desired[0]) * entry_side)
    rel = exit_deformed - state.centre
    m = len(state.track)
    on_track, cutting, ts = needle_track(tissue, state).needle_forces_on_tissue(
        state.d_free, state.multipliers[:m])
    on_tissue = (on_track.sum(axis=0) + cutting) * tissue.thickness
    disc = tissue.disc
    d_full = disc.expand(state.d_free)
    f_int = disc.internal_force_full(d_full)
    # full-space external force of the needle, for the clamp reaction: each track force
    # acts where its point is held (the entry, then the rest: their material points, or
    # their bumps over the wire)
    points = state.track.points
    full_rows = sp.vstack([_held_rows(tissue, part, radius) for part, radius in
                           ((points[:1], sc.needle.entry_radius_mm),
                            (points[1:], sc.needle.track_hold_radius_mm)) if len(part)])
    f_needle = full_rows.T @ on_track
    for tl in state.tip_loads:
        f_needle += np.outer(tl.spread_full, tl.magnitude * tissue.turn * ts.tangent[tl.point])
    grasp_force = np.zeros(2)
    if grasp is not None:
        holding = grasp.hold_at_rest.holding_forces(state.multipliers[m:])
        f_needle += disc.shape.evaluate(grasp.points).values.T @ holding
        grasp_force = holding.sum(axis=0) * tissue.thickness
    _, reactions = disc.support_reactions(d_full, f_int - f_needle)
    wall = time.perf_counter() - started
    timing = dict(tissue.timer.totals)
    timing["other"] = max(0.0, wall - sum(timing.values()))
    field = DisplacementField(disc.particles, disc.shape.dilation,
                              [disc.expand(d) for d in state.history])
    return InsertionResult(
        scenario=sc, plan=plan, steps=list(state.records), path=path,
        track_reference_mm=state.track.points.copy(), track_deformed_mm=ts.deformed.copy(),
        exit_point_mm=exit_ref, exit_point_deformed_mm=exit_deformed, desired_exit_mm=desired,
        desired_exit_deformed_mm=desired_def,
        exit_error_mm=float(abs(s_star - desired[0])), underbite_mm=underbite,
        exit_error_deformed_mm=float(np.linalg.norm(exit_deformed - desired_def)),
        exit_theta_rad=float(math.atan2(rel[1], rel[0])), displacement_field=field,
        wall_time_s=wall, timing_s=timing,
        clamp_reaction_N=reactions.sum(axis=0) * tissue.thickness,
        needle_force_on_tissue_N=on_tissue,
        exit_crossing_check_mm=abs(s_check - s_star) if check else -1.0,
        exit_on_arc=constrained, pose_miss_max_rad=pose_miss_max_rad, report=report,
        grasp_force_on_tissue_N=grasp_force, tissue_load=tissue_load(tissue, state),
        end_reason=end_reason, end_message=end_message)
