"""``StitchEnv``: one stitch as a Gymnasium episode, one insertion step per env step.

The env drives the library's own insertion loop (``stitchsim.insertion.StepwiseInsertion``
with a ``CommandedPose`` driver): each ``step`` sets the needle centre (and the grasper's
jaws) and advances the loop by one accepted step, so a controller sees exactly the
mechanics that ``simulate`` and ``execute`` run.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from stitchsim.config import check_number
from stitchsim.errors import ConvergenceError, InputError, InsertionEnded
from stitchsim.insertion.grasp import Grasp
from stitchsim.insertion.problem import NeedleTissue
from stitchsim.insertion.result import InsertionResult
from stitchsim.insertion.state import InsertionState
from stitchsim.insertion.stepwise import CommandedPose, StepwiseInsertion
from stitchsim.package_data import SCENARIOS_DIR
from stitchsim.planning.runner import perturbed
from stitchsim.scenario import GRASP_PULL_LIMIT_MM, Scenario, load_scenario
from stitchsim.studies.robustness import PARAMETERS, sample_perturbations

#: The 10x10 object of the paper (the env's default scenario).
DEFAULT_SCENARIO = SCENARIOS_DIR / "block_10x10.toml"
#: Largest needle-centre move per step, each component (mm): the open-loop planner's rate
#: limit (``OpenLoopPlanner.max_move_mm``).
MAX_CENTRE_MOVE_MM = 1.0
#: Largest jaws' move per step, each component (mm).
MAX_GRASP_MOVE_MM = 1.0
#: Reward per step: -AIM_MISS_WEIGHT x the aim miss (mm) (the desired exit's distance from
#: the needle circle).
AIM_MISS_WEIGHT = 0.1

#: Observation layout: name -> slice into the observation vector (see ``StitchEnv``).
OBSERVATION_FIELDS: dict[str, slice] = {
    "centre_mm": slice(0, 2),
    "theta_rad": slice(2, 3),
    "tip_mm": slice(3, 5),
    "entry_mm": slice(5, 7),
    "exit_marker_mm": slice(7, 9),
    "exit_marker_displacement_mm": slice(9, 11),
    "needle_force_N": slice(11, 13),
    "radius_mm": slice(13, 14),
    "exit_marker_step_mm": slice(14, 16),
}
#: ... and with a ``[grasp]`` scenario, appended:
GRASP_OBSERVATION_FIELDS: dict[str, slice] = {
    "grasp_force_N": slice(16, 18),
    "grasp_offset_mm": slice(18, 20),
}
OBSERVATION_SIZE = 16
GRASP_OBSERVATION_SIZE = 20


#: The options ``StitchEnv.reset`` accepts.
RESET_OPTIONS = ("tissue_spread", "bite_spread_mm", "tissue_changes")


def _check_changes(changes: Any) -> dict[str, float]:
    """``reset``'s ``tissue_changes``: a {parameter: c} mapping or five values (the order
    of ``robustness.PARAMETERS``), each c in (-1, 1)."""
    if not isinstance(changes, dict):
        values = np.asarray(changes, dtype=float).reshape(-1)
        if values.shape != (len(PARAMETERS),):
            raise InputError("StitchEnv.reset", "tissue_changes", f"needs "
                             f"{len(PARAMETERS)} values ({', '.join(PARAMETERS)}), got "
                             f"{values.size}")
        changes = dict(zip(PARAMETERS, values.tolist(), strict=True))
    unknown = set(changes) - set(PARAMETERS)
    if unknown:
        raise InputError("StitchEnv.reset", "tissue_changes", f"unknown parameter(s) "
                         f"{sorted(unknown)} (choose from {', '.join(PARAMETERS)})")
    return {name: float(check_number(value, "StitchEnv.reset", f"tissue_changes.{name}",
                                     gt=-1, lt=1)) for name, value in changes.items()}


def _load(scenario: str | Path | Scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        return load_scenario(scenario)
    raise InputError("StitchEnv", "scenario", f"must be a scenario file or a Scenario, got "
                     f"{type(scenario).__name__}")


class StitchEnv(gym.Env):
    """One stitch (needle insertion) on a scenario; each step turns the needle one step.

    Frames: the tissue plane of the block's reference configuration, x along the top edge,
    y up, the top edge at y = H (mm). Angles: rad, counter-clockwise from +x.

    Action (``Box``, float32, mm): the needle-centre increment (dx, dy) for this step, each
    in [-MAX_CENTRE_MOVE_MM, MAX_CENTRE_MOVE_MM]; with a ``[grasp]`` scenario also the
    jaws' increment (dx_g, dy_g), each in [-MAX_GRASP_MOVE_MM, MAX_GRASP_MOVE_MM] (the
    jaws' offset from their reference stays within +-GRASP_PULL_LIMIT_MM). Actions
    outside the box are clipped. The scenario's own ``grasp.pull_mm`` ramp is not used:
    the jaws move by the actions only (they start holding in place).

    Observation (``Box``, float32, shape (16,), with a grasp (20,)), after the last
    accepted step (at reset: the undeformed tissue, the needle at the entry):

    ====== =============================== ======================================== =====
    index  name                            what                                     unit
    ====== =============================== ======================================== =====
    0:2    ``centre_mm``                   needle centre O                          mm
    2      ``theta_rad``                   needle angle (polar angle of the tip     rad
                                           about O)
    3:5    ``tip_mm``                      needle tip, current position             mm
    5:7    ``entry_mm``                    entry point's material, current          mm
                                           position x(X_entry) = X_entry + u
    7:9    ``exit_marker_mm``              desired exit marker, current position    mm
                                           x(X_exit) = X_exit + u(X_exit)
    9:11   ``exit_marker_displacement_mm`` u(X_exit) = x(X_exit) - X_exit (the      mm
                                           aim rule's input, Algorithm 2)
    11:13  ``needle_force_N``              force of the tissue on the needle,       N
                                           whole object
    13     ``radius_mm``                   needle radius R                          mm
    14:16  ``exit_marker_step_mm``         the marker's move over the last step,    mm
                                           x_k(X_exit) - x_(k-1)(X_exit) (0 at reset)
    16:18  ``grasp_force_N``               force of the jaws on the tissue (grasp)  N
    18:20  ``grasp_offset_mm``             jaws' offset from their reference        mm
    ====== =============================== ======================================== =====

    Reward: per step, -aim_miss_weight x aim_miss_mm, with aim_miss_mm = | |x(X_exit) - O|
    - R | (how far the desired exit marker lies from the needle circle, mm); on the step
    the needle exits, -exit_error_mm instead (the reference distance between the exit
    point and the desired exit, ``InsertionResult.exit_error_mm``).

    Episode end: ``terminated`` when the needle exits (``info["exit_error_mm"]``,
    ``info["exit_point_mm"]``); ``truncated`` at ``max_steps`` steps
    (``info["truncated_reason"] = "step_limit"``), when a solve fails
    (``"numerical_failure"``) or when the insertion ends without an exit
    (``InsertionEnded``'s outcome: ``"left_tissue"``, ``"exit_not_reached"``);
    ``info["message"]`` says why. Every ``info`` has ``step``, ``aim_miss_mm`` and
    ``steps_kind`` (``"cut"``, ``"creep"`` or ``"exit"``; ``"start"`` at reset,
    ``"failed"`` on a step whose solve failed or whose insertion ended without an exit).

    Args:
        scenario: a scenario file (str or Path) or a ``Scenario``; default the paper's
            10x10 object.
        render_mode: None or ``"rgb_array"`` (``render`` returns the renderer's frame,
            (render_height, render_width, 3) uint8).
        max_steps: steps before the episode is truncated, >= 1 (default:
            2 ceil(pi / step_rad) + 5, the insertion loop's own limit).
        tissue_spread: relative spread s in [0, 1) of the tissue parameters (lambda, mu,
            friction, cutting force, thickness, each scaled by 1 + c, c in [-s, s]) drawn
            at every reset by the robustness study's sampler (``sample_perturbations``;
            one draw a reset is uniform in the box: for the hypercube's strata over n
            episodes pass its rows as ``tissue_changes``); 0: the nominal tissue.
        bite_spread_mm: half-width (mm) of the uniform draw of the bite centre's x about
            the scenario's at every reset; 0: the scenario's bite.
        aim_miss_weight: w >= 0, the per-step reward per mm of aim miss (1/mm).
        render_width: frame width (px), an integer >= 16; with a ``render_mode`` also even
            and in [64, 4096] (the renderer's sizes).
        render_height: frame height (px), likewise.

    Raises:
        InputError: a scenario that is neither a file nor a ``Scenario`` (or a bad file),
            an unknown ``render_mode``, or an argument out of its range (naming it).

    ``reset(options=...)`` accepts ``{"tissue_spread": s, "bite_spread_mm": b}`` for that
    episode, and ``{"tissue_changes": c}``: the relative changes themselves, a mapping
    from ``robustness.PARAMETERS`` names (``lam``, ``mu``, ``friction``, ``cutting``,
    ``thickness``) to c in (-1, 1), or five values in that order; e.g. the rows of
    ``sample_perturbations(n, s, seed)`` over n episodes, the robustness study's
    stratified samples (one draw per reset covers the box uniformly, without the
    hypercube's strata). ``info["tissue_changes"]`` reports the episode's changes. The
    same seed gives the same episode, bit for bit.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str | Path | Scenario = DEFAULT_SCENARIO,
                 render_mode: str | None = None, max_steps: int | None = None,
                 tissue_spread: float = 0.0, bite_spread_mm: float = 0.0,
                 aim_miss_weight: float = AIM_MISS_WEIGHT, render_width: int = 480,
                 render_height: int = 360):
        self.nominal = _load(scenario)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError("StitchEnv", "render_mode", f"must be None or 'rgb_array', got "
                             f"{render_mode!r}")
        self.render_mode = render_mode
        needle = self.nominal.needle
        default_steps = 2 * int(math.ceil(math.pi / needle.step_rad)) + 5
        self.max_steps = int(check_number(default_steps if max_steps is None else max_steps,
                                          "StitchEnv", "max_steps", integer=True, ge=1))
        self.tissue_spread = self._check_spread(tissue_spread)
        self.bite_spread_mm = self._check_bite_spread(bite_spread_mm)
        self.aim_miss_weight = float(check_number(aim_miss_weight, "StitchEnv",
                                                  "aim_miss_weight", ge=0))
        self.render_size = (int(check_number(render_width, "StitchEnv", "render_width",
                                             integer=True, ge=16)),
                            int(check_number(render_height, "StitchEnv", "render_height",
                                             integer=True, ge=16)))
        if render_mode is not None:  # the renderer's own size rules, checked up front
            from stitchsim.render.settings import check_size

            try:
                check_size(*self.render_size)
            except InputError as exc:
                raise InputError("StitchEnv", f"render_{exc.field}", exc.problem) from None
        self.has_grasp = self.nominal.grasp is not None
        n_action = 4 if self.has_grasp else 2
        high = np.array([MAX_CENTRE_MOVE_MM] * 2 + [MAX_GRASP_MOVE_MM] * (n_action - 2),
                        dtype=np.float32)
        self.action_space = spaces.Box(-high, high, dtype=np.float32)
        size = GRASP_OBSERVATION_SIZE if self.has_grasp else OBSERVATION_SIZE
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        self._renderer = None
        self.scenario: Scenario = self.nominal
        self.insertion: StepwiseInsertion | None = None
        self.driver: CommandedPose | None = None
        self.steps_taken = 0
        self._ended = True
        self._marker_mm: np.ndarray | None = None  # the marker of the last observation
        self._last_observed: tuple[np.ndarray, float] | None = None
        #: this episode's relative tissue changes {parameter: c}
        self.tissue_changes: dict[str, float] = {}

    # --------------------------------------------------------------- checks
    def _check_spread(self, spread: Any) -> float:
        return float(check_number(spread, "StitchEnv", "tissue_spread", ge=0, lt=1))

    def _check_bite_spread(self, spread: Any) -> float:
        spread = float(check_number(spread, "StitchEnv", "bite_spread_mm", ge=0))
        if spread > 0:
            for sign in (-1.0, 1.0):  # the extreme bites must be valid scenarios
                x = self.nominal.bite.centre_x_mm + sign * spread
                try:
                    self.nominal.with_values(**{"bite.centre_x_mm": x})
                except InputError as exc:
                    raise InputError("StitchEnv", "bite_spread_mm",
                                     f"{spread:g} mm moves the bite centre to x = {x:g} mm: "
                                     f"{exc.problem}") from None
        return spread

    # ---------------------------------------------------------------- reset
    def episode_scenario(self, tissue_spread: float, bite_spread_mm: float,
                         tissue_changes: dict[str, float] | None = None) -> Scenario:
        """This episode's scenario: the nominal one with each tissue parameter p scaled,
        p (1 + c), by ``tissue_changes`` or else by a Latin-hypercube draw of c in
        [-tissue_spread, tissue_spread] (``robustness.sample_perturbations``), and the
        bite centre moved by a uniform draw in [-bite_spread_mm, bite_spread_mm] (mm);
        the draws come from ``np_random``. Sets ``tissue_changes``.

        Args:
            tissue_spread: the largest relative change c, dimensionless, in [0, 1); 0: no
                draw.
            bite_spread_mm: half-width of the bite centre's draw, mm; 0: no draw.
            tissue_changes: the relative changes by ``robustness.PARAMETERS`` name
                (dimensionless); given, no tissue draw is made.

        Returns:
            The episode's ``Scenario``.
        """
        scenario = self.nominal
        if tissue_changes is None and tissue_spread > 0:
            seed = int(self.np_random.integers(2**31 - 1))
            row = sample_perturbations(1, tissue_spread, seed=seed)[0]
            tissue_changes = dict(zip(PARAMETERS, row.tolist(), strict=True))
        self.tissue_changes = dict(tissue_changes or {})
        if tissue_changes:
            scenario = perturbed(scenario, tissue_changes)
        if bite_spread_mm > 0:
            shift = float(self.np_random.uniform(-bite_spread_mm, bite_spread_mm))
            scenario = scenario.with_values(**{"bite.centre_x_mm":
                                               scenario.bite.centre_x_mm + shift})
        return scenario

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: a new scenario (``episode_scenario``), the needle at the entry.

        Args:
            seed: seeds ``np_random`` (Gymnasium's rule: None keeps the generator).
            options: ``RESET_OPTIONS`` for this episode (class docstring).

        Returns:
            (observation, info): the observation of the undeformed tissue ((16,) or (20,)
            float32, the class docstring's layout) and info with ``step`` 0,
            ``aim_miss_mm`` (mm), ``steps_kind`` "start", ``scenario``,
            ``bite_centre_x_mm`` (mm) and ``tissue_changes``.

        Raises:
            InputError: an unknown option or a bad value.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise InputError("StitchEnv.reset", "options", f"unknown option(s) "
                             f"{sorted(unknown)} (choose from {', '.join(RESET_OPTIONS)})")
        spread = self._check_spread(options.get("tissue_spread", self.tissue_spread))
        bite = self._check_bite_spread(options.get("bite_spread_mm", self.bite_spread_mm))
        changes = options.get("tissue_changes")
        self.scenario = self.episode_scenario(
            spread, bite, None if changes is None else _check_changes(changes))
        # a new NeedleTissue per episode: its linear solver keeps the last factorisation
        # (the Krylov preconditioner), which would carry one episode into the next; the
        # RKPM model itself is shared (``tissue_model``'s cache)
        tissue = NeedleTissue(self.scenario)
        grasp = None if self.scenario.grasp is None else Grasp.of_spec(tissue,
                                                                        self.scenario.grasp)
        self.driver = CommandedPose(tissue.centre0)
        self.insertion = StepwiseInsertion(tissue, self.driver, grasp)
        self.steps_taken = 0
        self._ended = False
        self._marker_mm = None
        observation, aim_miss = self._observe(self.insertion.state)
        return observation, {"step": 0, "aim_miss_mm": aim_miss, "steps_kind": "start",
                             "scenario": self.scenario.name,
                             "bite_centre_x_mm": self.scenario.bite.centre_x_mm,
                             "tissue_changes": dict(self.tissue_changes)}

    # ----------------------------------------------------------------- step
    def step(self, action: np.ndarray
             ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move the needle centre (and jaws) by ``action`` and advance one accepted step.

        Args:
            action: (2,) or, with a grasp, (4,) float, mm: the needle-centre increment
                (dx, dy), then the jaws' (dx_g, dy_g); clipped to the action box.

        Returns:
            (observation, reward, terminated, truncated, info) as in the class docstring;
            a failed solve or a physical end truncates the episode, it does not raise.

        Raises:
            RuntimeError: no episode is running (before ``reset`` or after its end).
        """
        if self.insertion is None or self._ended:
            raise RuntimeError("StitchEnv.step: call reset() first (the episode has ended)")
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.action_space.shape),
                    self.action_space.low, self.action_space.high)
        driver = self.driver
        driver.centre_mm = driver.centre_mm + a[:2]
        if self.has_grasp:
            driver.grasp_offset_mm = np.clip(driver.grasp_offset_mm + a[2:4],
                                             -GRASP_PULL_LIMIT_MM, GRASP_PULL_LIMIT_MM)
        self.steps_taken += 1
        info: dict[str, Any] = {"step": self.steps_taken}
        try:
            outcome = self.insertion.advance()
        except InsertionEnded as exc:
            return self._truncate(exc.outcome, str(exc), info)
        except ConvergenceError as exc:
            return self._truncate("numerical_failure", str(exc), info)
        if isinstance(outcome, InsertionResult):
            self._ended = True
            observation, aim_miss = self._observe_result(outcome)
            info.update(aim_miss_mm=aim_miss, steps_kind="exit",
                        exit_error_mm=float(outcome.exit_error_mm),
                        exit_point_mm=outcome.exit_point_mm.copy())
            return observation, -float(outcome.exit_error_mm), True, False, info
        observation, aim_miss = self._observe(outcome)
        info.update(aim_miss_mm=aim_miss, steps_kind=self.insertion.loop.commands[-1][1])
        if self.steps_taken >= self.max_steps:
            self._ended = True
            info.update(truncated_reason="step_limit",
                        message=f"no exit within max_steps = {self.max_steps} steps")
            return observation, -self.aim_miss_weight * aim_miss, False, True, info
        return observation, -self.aim_miss_weight * aim_miss, False, False, info

    def _truncate(self, reason: str, message: str, info: dict[str, Any]):
        """The episode cut short without an exit: the last accepted state is observed."""
        self._ended = True
        observation, aim_miss = self._last_observed  # the state has not changed
        info.update(aim_miss_mm=aim_miss, steps_kind="failed", truncated_reason=reason,
                    message=message)
        return observation, -self.aim_miss_weight * aim_miss, False, True, info

    # ---------------------------------------------------------- observation
    def _pack(self, centre: np.ndarray, theta: float, tip: np.ndarray, entry: np.ndarray,
              marker: np.ndarray, marker_u: np.ndarray, needle_force: np.ndarray,
              grasp_force: np.ndarray, grasp_offset: np.ndarray) -> tuple[np.ndarray, float]:
        radius = self.scenario.needle.radius_mm
        marker = np.asarray(marker, dtype=float)
        marker_step = np.zeros(2) if self._marker_mm is None else marker - self._marker_mm
        self._marker_mm = marker
        parts = [centre, [theta], tip, entry, marker, marker_u, needle_force, [radius],
                 marker_step]
        if self.has_grasp:
            parts += [grasp_force, grasp_offset]
        observation = np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts])
        aim_miss = abs(float(np.linalg.norm(marker - centre)) - radius)
        self._last_observed = (observation.astype(np.float32), aim_miss)
        return self._last_observed

    def _observe(self, state: InsertionState) -> tuple[np.ndarray, float]:
        """(observation, aim_miss_mm) of an accepted state (see the class docstring)."""
        tissue = self.insertion.tissue
        references = np.array([self.scenario.entry_point_mm, self.scenario.desired_exit_mm])
        u = tissue.displacement_function(state.d_free)(references)
        if state.records:
            record = state.records[-1]
            tip, needle_force, grasp_force = (record.tip_deformed_mm, record.needle_force_N,
                                              record.grasp_force_N)
        else:
            tip, needle_force, grasp_force = references[0], np.zeros(2), np.zeros(2)
        return self._pack(state.centre, state.theta_rad, tip, references[0] + u[0],
                          references[1] + u[1], u[1], needle_force, grasp_force,
                          state.grasp_offset_mm)

    def _observe_result(self, result: InsertionResult) -> tuple[np.ndarray, float]:
        """(observation, aim_miss_mm) after the exit step, from the result."""
        record = result.steps[-1]
        references = np.array([self.scenario.entry_point_mm, self.scenario.desired_exit_mm])
        u = result.displacement(references)
        offset = (np.zeros(2) if record.grasp_centre_mm is None or result.path.grasp is None
                  else record.grasp_centre_mm - result.path.grasp.reference_mm)
        return self._pack(record.centre_mm, record.theta_rad, record.tip_deformed_mm,
                          references[0] + u[0], references[1] + u[1], u[1],
                          record.needle_force_N, record.grasp_force_N, offset)

    # --------------------------------------------------------------- render
    def render(self) -> np.ndarray | None:
        """The renderer's frame of the current state ((H, W, 3) uint8), or None.

        Returns:
            (render_height, render_width, 3) uint8, or None (with a warning) without a
            ``render_mode``.

        Raises:
            RuntimeError: before the first ``reset``.
        """
        if self.render_mode is None:
            gym.logger.warn("StitchEnv.render: render_mode is None (use 'rgb_array')")
            return None
        if self.insertion is None:
            raise RuntimeError("StitchEnv.render: call reset() first")
        from stitchsim.env.render import EnvFrames

        if self._renderer is None:
            self._renderer = EnvFrames(*self.render_size)
        return self._renderer.frame(self.insertion)

    def close(self) -> None:
        """Release the renderer, if one was opened."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


def observation_field(observation: np.ndarray, name: str) -> np.ndarray:
    """The named part of an observation (``OBSERVATION_FIELDS``, ``GRASP_OBSERVATION_FIELDS``)
    as a float64 array.

    Args:
        observation: (..., 16) or (..., 20) a ``StitchEnv`` observation (or a batch).
        name: the field's name, e.g. ``"centre_mm"``.

    Returns:
        (..., k) float64, the field's k components in its unit (the class docstring's
        table).

    Raises:
        KeyError: an unknown field name.
    """
    fields = {**OBSERVATION_FIELDS, **GRASP_OBSERVATION_FIELDS}
    if name not in fields:
        raise KeyError(f"unknown observation field {name!r} (choose from {', '.join(fields)})")
    return np.asarray(observation, dtype=np.float64)[..., fields[name]]


__all__ = ["AIM_MISS_WEIGHT", "DEFAULT_SCENARIO", "GRASP_OBSERVATION_FIELDS",
           "MAX_CENTRE_MOVE_MM", "MAX_GRASP_MOVE_MM", "OBSERVATION_FIELDS", "StitchEnv",
           "observation_field"]
