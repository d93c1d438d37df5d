"""The stitch as the robot sees it: needle poses per insertion step, and their sub-waypoints.

The insertion simulation gives, per step n = 0..N, the tip angle ``theta_rad[n]`` (radians,
counter-clockwise from +x_t about the tissue normal n_t), the needle centre ``centre_mm[n]``
(tissue plane, mm) and optionally the force (N) and moment (N mm, about n_t, at the centre)
that the tissue exerts on the needle. Each step n -> n+1 lasts ``step_time_s``; the needle's
radius R (mm, the scenario's ``needle.radius_mm``) sets how far a centre motion is, in
insertion steps of R * step_rad of tip travel.

A counter-traction plan adds the grasper: per step the jaws' centre ``grasp_centre_mm[n]``
(tissue plane, mm: the plan's ``GraspPath.centre_mm``, the reference position before the
first step) and the force ``grasp_force_N[n]`` (N, tissue plane) of the jaws on the tissue;
the tissue pushes the forceps with minus that force.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stitchsim.errors import InputError
from stitchsim.needles import DEFAULT_NEEDLE, NEEDLE_PRESETS

NOMINAL_STEP_RAD = 0.08
"""Nominal needle rotation per insertion step (rad)."""

DEFAULT_WAYPOINTS_PER_STEP = 5
"""IK sub-waypoints per insertion step (at least 5, so each IK target moves little)."""

DEFAULT_RADIUS_MM = NEEDLE_PRESETS[DEFAULT_NEEDLE].radius_mm
"""Needle radius (mm) of a Stitch that does not give one: the SH needle's 8.88 mm."""


@dataclass(frozen=True)
class Stitch:
    """Needle poses (and optionally tissue loads on the needle) per insertion step.

    Attributes:
        theta_rad: (N+1,) tip angle about the centre, rad, CCW from +x_t.
        centre_mm: (N+1, 2) needle centre in the tissue plane, mm.
        needle_force_N: (N+1, 2) force of the tissue on the needle, tissue plane, N; or None.
        needle_moment_Nmm: (N+1,) moment of the tissue on the needle about its centre and
            n_t, N mm; or None.
        nominal_step_rad: the insertion's step_rad (rad; sets the needle's turn rate).
        radius_mm: the needle's radius R, mm (a centre motion of R * nominal_step_rad takes
            one step's time).
        grasp_centre_mm: (N+1, 2) the forceps jaws' centre in the tissue plane, mm; None
            without a grasp.
        grasp_force_N: (N+1, 2) force of the jaws on the tissue (tissue plane, N); or None.
        grasp_width_mm: the jaws' width along the surface, mm (with a grasp).

    Raises:
        InputError: fewer than 2 poses, arrays of the wrong shape or not finite, a needle
            that does not turn, a step or radius not > 0, a grasp force without grasp
            centres, or a grasp without a width > 0.
    """

    theta_rad: NDArray[np.float64]
    centre_mm: NDArray[np.float64]
    needle_force_N: NDArray[np.float64] | None = None
    needle_moment_Nmm: NDArray[np.float64] | None = None
    nominal_step_rad: float = NOMINAL_STEP_RAD
    radius_mm: float = DEFAULT_RADIUS_MM
    grasp_centre_mm: NDArray[np.float64] | None = None
    grasp_force_N: NDArray[np.float64] | None = None
    grasp_width_mm: float | None = None

    def __post_init__(self) -> None:
        theta = np.asarray(self.theta_rad, dtype=float).reshape(-1)
        centre = np.asarray(self.centre_mm, dtype=float)
        if theta.size < 2:
            raise InputError(f"stitch: need at least 2 steps, got {theta.size}")
        if centre.shape != (theta.size, 2):
            raise InputError(
                f"stitch: centre_mm must have shape ({theta.size}, 2), got {centre.shape}"
            )
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(centre))):
            raise InputError("stitch: theta_rad and centre_mm must be finite")
        if theta[-1] == theta[0]:
            raise InputError("stitch: the needle does not turn (theta_rad[-1] == theta_rad[0])")
        for name in ("nominal_step_rad", "radius_mm"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise InputError(f"stitch: {name} must be > 0, got {value!r}")
        object.__setattr__(self, "theta_rad", theta)
        object.__setattr__(self, "centre_mm", centre)
        if self.needle_force_N is not None:
            force = np.asarray(self.needle_force_N, dtype=float)
            if force.shape != (theta.size, 2) or not np.all(np.isfinite(force)):
                raise InputError(
                    f"stitch: needle_force_N must be finite with shape ({theta.size}, 2), "
                    f"got {force.shape}"
                )
            object.__setattr__(self, "needle_force_N", force)
        if self.needle_moment_Nmm is not None:
            moment = np.asarray(self.needle_moment_Nmm, dtype=float).reshape(-1)
            if moment.shape != theta.shape or not np.all(np.isfinite(moment)):
                raise InputError(
                    f"stitch: needle_moment_Nmm must be finite with shape ({theta.size},), "
                    f"got {moment.shape}"
                )
            object.__setattr__(self, "needle_moment_Nmm", moment)
        for name in ("grasp_centre_mm", "grasp_force_N"):
            value = getattr(self, name)
            if value is None:
                continue
            array = np.asarray(value, dtype=float)
            if array.shape != (theta.size, 2) or not np.all(np.isfinite(array)):
                raise InputError(f"stitch: {name} must be finite with shape ({theta.size}, 2), "
                                 f"got {array.shape}")
            object.__setattr__(self, name, array)
        if self.grasp_force_N is not None and self.grasp_centre_mm is None:
            raise InputError("stitch: grasp_force_N without grasp_centre_mm")
        if self.grasp_centre_mm is not None:
            width = self.grasp_width_mm
            if width is None or not (np.isfinite(width) and width > 0.0):
                raise InputError(f"stitch: grasp_width_mm must be > 0 with a grasp, got {width!r}")

    @property
    def has_grasp(self) -> bool:
        """True for a counter-traction stitch (the forceps on a second arm)."""
        return self.grasp_centre_mm is not None

    @property
    def n_steps(self) -> int:
        """Number of insertion steps N (there are N+1 poses)."""
        return self.theta_rad.size - 1

    @property
    def direction(self) -> int:
        """-1 for a clockwise stitch (theta decreasing), +1 for counter-clockwise."""
        return 1 if self.theta_rad[-1] > self.theta_rad[0] else -1


def synthetic_stitch(
    height_mm: float,
    centre_x_mm: float = 25.0,
    step_rad: float = NOMINAL_STEP_RAD,
    centre_shift_mm: ArrayLike = (0.0, 0.0),
    direction: int = -1,
    with_loads: bool = False,
    radius_mm: float = DEFAULT_RADIUS_MM,
) -> Stitch:
    """A test stitch: the tip turns from 0 to -pi (clockwise) in equal steps of ~``step_rad``.

    There are N = round(pi / step_rad) equal steps (39 steps of 0.0806 rad for 0.08 rad):
    equal steps keep the needle's angular speed constant, as in the insertion simulation.

    The centre starts at (centre_x_mm, height_mm) on the top surface and moves linearly by
    ``centre_shift_mm`` over the stitch. For direction = +1 the tip turns from pi to 2 pi
    (counter-clockwise, entering at centre - R and leaving at centre + R). With
    ``with_loads`` a smooth synthetic tissue load is attached: 0.5 N sin(pi s) against the
    tip's direction of motion and a moment of -direction * 2 N mm sin(pi s), s in [0, 1]
    the stitch progress. ``radius_mm`` is the needle's radius R (the Stitch's radius_mm).

    Args:
        height_mm: the block's height H (the top surface), mm.
        centre_x_mm: the centre's start x_t, tissue plane, mm.
        step_rad: the nominal turn per step, rad.
        centre_shift_mm: (2,) the centre's motion over the stitch, tissue plane, mm.
        direction: -1 clockwise (0 to -pi), +1 counter-clockwise (pi to 2 pi).
        with_loads: attach the synthetic tissue load.
        radius_mm: the needle's radius R, mm.

    Returns:
        The ``Stitch`` (N + 1 poses).
    """
    start = 0.0 if direction == -1 else np.pi
    n_steps = max(1, round(np.pi / step_rad))
    theta = start + direction * np.linspace(0.0, np.pi, n_steps + 1)
    progress = (theta - theta[0]) / (theta[-1] - theta[0])
    centre = np.array([centre_x_mm, height_mm]) + np.outer(progress, centre_shift_mm)
    if not with_loads:
        return Stitch(theta, centre, radius_mm=radius_mm)
    tip_velocity_dir = direction * np.column_stack([-np.sin(theta), np.cos(theta)])
    envelope = np.sin(np.pi * progress)
    force = -0.5 * envelope[:, None] * tip_velocity_dir
    moment = -direction * 2.0 * envelope
    return Stitch(theta, centre, force, moment, radius_mm=radius_mm)


@dataclass(frozen=True)
class StitchWaypoints:
    """The stitch resampled for the IK: K sub-waypoints per insertion step.

    Attributes:
        step: (M,) fractional insertion step index n + k/K.
        time_s: (M,) time since the start of the stitch, s.
        theta_rad: (M,) tip angle (linear in time within each step: the angle on the
            circle), rad.
        centre_mm: (M, 2) needle centre (linear in time within each step), tissue plane, mm.
        needle_force_N: (M, 2) or None, linearly interpolated; tissue plane, N.
        needle_moment_Nmm: (M,) or None, linearly interpolated; about n_t, N mm.
        grasp_centre_mm: (M, 2) or None: the jaws' centre, linearly interpolated; tissue
            plane, mm.
        grasp_force_N: (M, 2) or None: the jaws' force on the tissue, linearly interpolated;
            tissue plane, N.
    """

    step: NDArray[np.float64]
    time_s: NDArray[np.float64]
    theta_rad: NDArray[np.float64]
    centre_mm: NDArray[np.float64]
    needle_force_N: NDArray[np.float64] | None
    needle_moment_Nmm: NDArray[np.float64] | None
    grasp_centre_mm: NDArray[np.float64] | None = None
    grasp_force_N: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return self.step.size


def interpolate_stitch(
    stitch: Stitch,
    step_time_s: float,
    waypoints_per_step: int = DEFAULT_WAYPOINTS_PER_STEP,
) -> StitchWaypoints:
    """Resample a stitch at K = waypoints_per_step sub-waypoints per step (M = N K + 1).

    Waypoint m is at fractional step s_m = m / K; every quantity is interpolated linearly
    in s between the insertion steps. Time: the needle tip moves at a constant speed, one
    nominal step (R step_rad of arc, R = stitch.radius_mm) per step_time_s: a step lasts
    step_time_s times the larger of its turn / step_rad and its centre motion / (R step_rad),
    at least a tenth of step_time_s. So a step in which the tip runs ahead on a sagging tissue
    takes longer, and the short last step to the exit point is short in time (no sudden stop).

    Args:
        stitch: the poses per insertion step.
        step_time_s: the time of one nominal step, s.
        waypoints_per_step: K, at least 1.

    Returns:
        The ``StitchWaypoints`` (M = N K + 1 rows).

    Raises:
        ValueError: ``waypoints_per_step`` < 1.
    """
    if waypoints_per_step < 1:
        raise ValueError(f"waypoints_per_step must be >= 1, got {waypoints_per_step}")
    steps = np.arange(stitch.n_steps * waypoints_per_step + 1) / waypoints_per_step
    knots = np.arange(stitch.n_steps + 1, dtype=float)

    def resample(values: NDArray[np.float64]) -> NDArray[np.float64]:
        if values.ndim == 1:
            return np.interp(steps, knots, values)
        return np.column_stack([np.interp(steps, knots, column) for column in values.T])

    turn = np.abs(np.diff(stitch.theta_rad)) / stitch.nominal_step_rad
    radius_step = stitch.radius_mm * stitch.nominal_step_rad
    shift = np.linalg.norm(np.diff(stitch.centre_mm, axis=0), axis=1) / radius_step
    duration = step_time_s * np.maximum(np.maximum(turn, shift), 0.1)
    knot_time = np.concatenate([[0.0], np.cumsum(duration)])
    return StitchWaypoints(
        step=steps,
        time_s=np.interp(steps, knots, knot_time),
        theta_rad=resample(stitch.theta_rad),
        centre_mm=resample(stitch.centre_mm),
        needle_force_N=None if stitch.needle_force_N is None else resample(stitch.needle_force_N),
        needle_moment_Nmm=(
            None if stitch.needle_moment_Nmm is None else resample(stitch.needle_moment_Nmm)
        ),
        grasp_centre_mm=(
            None if stitch.grasp_centre_mm is None else resample(stitch.grasp_centre_mm)
        ),
        grasp_force_N=None if stitch.grasp_force_N is None else resample(stitch.grasp_force_N),
    )


def stitch_from_result(result, with_loads: bool = False) -> Stitch:
    """The needle poses of an insertion result: step 0 (centre on the surface, tip at the
    entry point) then the pose after each step; optionally the tissue's load on the needle
    (zero before the first step). The step and radius are the scenario's needle's.

    A plan with a grasp (``result.path.grasp``) adds the jaws' centre per step: the
    grasp's reference point at step 0, then each step record's ``grasp_centre_mm`` (the
    records, like the needle poses here, are the steps the tissue kept: a creep step
    replaces the one before, so record k is not path pose k), and with the loads the
    jaws' force on the tissue (``grasp_force_N`` of each step, zero before the first).

    Args:
        result: an ``InsertionResult``.
        with_loads: also the needle's force (N) and moment (N mm) and the grasp's force (N)
            per step.

    Returns:
        The ``Stitch``: N + 1 poses for N step records.

    Raises:
        InputError: a plan with a grasp whose steps lack ``grasp_centre_mm``.
    """
    sc = result.scenario
    centre0 = np.array([sc.bite.centre_x_mm, sc.tissue.height_mm])
    entry = np.asarray(result.track_reference_mm[0], dtype=float)
    theta0 = float(np.arctan2(entry[1] - centre0[1], entry[0] - centre0[0]))
    theta = np.array([theta0] + [s.theta_rad for s in result.steps])
    centre = np.vstack([centre0] + [np.asarray(s.centre_mm, dtype=float) for s in result.steps])
    step = sc.needle.step_rad
    radius = sc.needle.radius_mm
    grasp = getattr(getattr(result, "path", None), "grasp", None)
    grasp_centre = grasp_width = grasp_force = None
    if grasp is not None:
        if any(s.grasp_centre_mm is None for s in result.steps):
            raise InputError("stitch: a plan with a grasp whose steps lack grasp_centre_mm")
        grasp_centre = np.vstack([grasp.reference_mm] + [s.grasp_centre_mm
                                                         for s in result.steps])
        grasp_width = grasp.width_mm
        if with_loads:
            grasp_force = np.vstack([np.zeros(2)] + [np.asarray(s.grasp_force_N, dtype=float)
                                                     for s in result.steps])
    extra = {"nominal_step_rad": step, "radius_mm": radius, "grasp_centre_mm": grasp_centre,
             "grasp_force_N": grasp_force, "grasp_width_mm": grasp_width}
    if not with_loads:
        return Stitch(theta, centre, **extra)
    force = np.vstack([np.zeros(2)] + [np.asarray(s.needle_force_N) for s in result.steps])
    moment = np.array([0.0] + [s.needle_moment_Nmm for s in result.steps])
    return Stitch(theta, centre, force, moment, **extra)


#: A path pose is a step record's pose when they agree to this (mm and rad).
POSE_MATCH_TOL = 1e-9


def along_path(stitch: Stitch, path) -> Stitch:
    """``stitch`` (entry pose, then one pose per step record) on the poses the needle went
    through: the entry pose, then every pose of the executed ``path`` (a ``NeedlePath``:
    each accepted cut and creep pose, the creep poses a later step replaced included, and
    the exit pose), so that none of them goes unchecked. The needle never turns back (as in
    the step records, ``InsertionLoop._record``): a path angle behind the one before it (the
    exit point can lie a little behind the last tip where the surface tents over it) is held
    at that one. Loads and grasp forces: a pose the records hold takes its record's; one
    that a later step replaced takes that step's (the next record's), and the exit pose the
    last record's.

    Args:
        stitch: the entry pose and the step records' poses (``stitch_from_result``).
        path: the executed ``NeedlePath`` (tissue plane, mm and rad), with its grasp path
            where the plan has one.

    Returns:
        A ``Stitch`` of 1 + len(path) poses.
    """
    theta, centre = stitch.theta_rad[1:], stitch.centre_mm[1:]
    turn = np.sign(stitch.theta_rad[-1] - stitch.theta_rad[0])
    path_theta = np.array(path.theta_rad, dtype=float)
    for k in range(1, path_theta.size):
        if turn * (path_theta[k] - path_theta[k - 1]) < 0:
            path_theta[k] = path_theta[k - 1]
    index: list[int | None] = []
    first = 0
    for k in range(len(path)):
        match = next((m for m in range(first, len(theta))
                      if abs(theta[m] - path_theta[k]) <= POSE_MATCH_TOL
                      and np.abs(centre[m] - path.centre_mm[k]).max() <= POSE_MATCH_TOL),
                     None)
        index.append(match)
        if match is not None:
            first = match + 1
    filled, later = [0] * len(index), len(theta) - 1
    for k in range(len(index) - 1, -1, -1):  # unmatched: the next record's
        later = index[k] if index[k] is not None else later
        filled[k] = later + 1  # + 1: row 0 of the stitch is the entry pose

    def rows(values):
        return None if values is None else np.vstack([values[:1], values[filled]])

    moment = stitch.needle_moment_Nmm
    grasp = None
    if stitch.grasp_centre_mm is not None and path.grasp is not None:
        grasp = np.vstack([stitch.grasp_centre_mm[:1], path.grasp.centre_mm])
    return Stitch(np.concatenate([stitch.theta_rad[:1], path_theta]),
                  np.vstack([stitch.centre_mm[:1], path.centre_mm]),
                  rows(stitch.needle_force_N),
                  None if moment is None else np.concatenate([moment[:1], moment[filled]]),
                  nominal_step_rad=stitch.nominal_step_rad, radius_mm=stitch.radius_mm,
                  grasp_centre_mm=grasp, grasp_force_N=rows(stitch.grasp_force_N),
                  grasp_width_mm=stitch.grasp_width_mm)


def stitch_from_result_dict(data: Any, scenario, source: str, with_loads: bool = True,
                            executed: bool = False) -> Stitch:
    """stitch_from_result for a result written as JSON (``InsertionResult.to_dict()``, e.g.
    ``stitchsim run --json``; extra top-level keys are ignored) of ``scenario``: the needle
    poses of its ``steps``, the loads, and the grasp of ``path.grasp`` if any. The entry
    point is the scenario's (the JSON has no track). ``executed``: on the executed path
    (``along_path``) where the JSON has one.

    Args:
        data: the parsed JSON.
        scenario: the scenario the result must be of (name and physics digest).
        source: the file's name, for the messages.
        with_loads: also the needle's and the grasp's loads.
        executed: on the executed path where the JSON has one.

    Returns:
        The ``Stitch``.

    Raises:
        InputError: one line naming ``source``, for a file that is not such a result or is
            of another scenario.
    """
    from stitchsim.needle_path import GraspPath, NeedlePath

    if not isinstance(data, dict):
        raise InputError(f"{source}: not a stitchsim result (a JSON object is expected)")
    name = data.get("scenario")
    if isinstance(name, dict):  # the stored-result layout: {"scenario": {...}, "result": {...}}
        name, data = name.get("name"), data.get("result", {})
    if name is not None and name != scenario.name:
        raise InputError(f"{source}: a result of scenario {name!r}, not {scenario.name!r}")
    digest = data.get("scenario_sha256")
    if digest is not None:
        from stitchsim.scenario import physics_digest

        if digest != physics_digest(scenario):
            raise InputError(f"{source}: a result of another scenario than {scenario.source} "
                             f"(same name {scenario.name!r}, other physics: scenario_sha256 "
                             f"{digest}, not {physics_digest(scenario)})")
    from stitchsim.results import check_stored_numbers

    check_stored_numbers(source, data, "result")
    try:
        steps = data["steps"]
        sc = scenario
        centre0 = np.array([sc.bite.centre_x_mm, sc.tissue.height_mm])
        entry = np.asarray(sc.entry_point_mm, dtype=float)
        theta0 = float(np.arctan2(entry[1] - centre0[1], entry[0] - centre0[0]))
        theta = np.array([theta0] + [float(s["theta_rad"]) for s in steps])
        centre = np.vstack([centre0] + [np.asarray(s["centre_mm"], dtype=float).reshape(2)
                                        for s in steps])
        grasp_data = (data.get("path") or {}).get("grasp")
        grasp = None if grasp_data is None else GraspPath.from_dict(grasp_data)
        extra: dict[str, Any] = {"nominal_step_rad": sc.needle.step_rad,
                                 "radius_mm": sc.needle.radius_mm}
        if grasp is not None:  # per step record (see stitch_from_result)
            extra["grasp_centre_mm"] = np.vstack(
                [grasp.reference_mm] + [np.asarray(s["grasp_centre_mm"], dtype=float)
                                        for s in steps])
            extra["grasp_width_mm"] = grasp.width_mm
        path = NeedlePath.from_dict(data["path"]) if executed and data.get("path") else None

        def on_path(stitch: Stitch) -> Stitch:
            return stitch if path is None else along_path(stitch, path)

        if not with_loads:
            return on_path(Stitch(theta, centre, **extra))
        force = np.vstack([np.zeros(2)] + [np.asarray(s["needle_force_N"], dtype=float)
                                           for s in steps])
        moment = np.array([0.0] + [float(s["needle_moment_Nmm"]) for s in steps])
        if grasp is not None:
            extra["grasp_force_N"] = np.vstack(
                [np.zeros(2)] + [np.asarray(s.get("grasp_force_N", [0.0, 0.0]), dtype=float)
                                 for s in steps])
        return on_path(Stitch(theta, centre, force, moment, **extra))
    except InputError as exc:
        text = str(exc)
        raise (exc if text.startswith(f"{source}:") else
               InputError(f"{source}: not a usable stitchsim result ({text})")) from None
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{source}: not a stitchsim result ({exc.__class__.__name__}: "
                         f"{exc})") from None
