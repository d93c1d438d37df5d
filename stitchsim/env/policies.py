"""Policies for ``StitchEnv`` that are pure functions of the observation."""

from __future__ import annotations

import numpy as np

from stitchsim.env.stitch_env import (
    GRASP_OBSERVATION_SIZE,
    MAX_CENTRE_MOVE_MM,
    observation_field,
)


def aim_policy(observation: np.ndarray) -> np.ndarray:
    """The aim rule (Algorithm 2, the open-loop planner's ``"aim"`` form) as a policy.

    The planner solves each step's equilibrium for trial centres until the desired exit
    marker lies on the needle circle there; a policy sees the tissue only after each step.
    So it aims at the marker extrapolated by its last move, x_e = x_k(X_exit) + (x_k -
    x_(k-1))(X_exit) (the marker moves smoothly with the needle), and from the observed
    centre O and the needle radius R takes the point on the line from x_e through O whose
    circle passes through it,

        O' = x_e + R (O - x_e) / |O - x_e|,

    moved at most ``MAX_CENTRE_MOVE_MM`` (the planner's rate limit, along that line).

    Args:
        observation: (16,) or, with a grasp, (20,) a ``StitchEnv`` observation.

    Returns:
        (2,) float32 the needle-centre increment O' - O (mm); with a grasp (4,), the jaws'
        increment zero (they hold where they are).
    """
    obs = np.asarray(observation)
    centre = observation_field(obs, "centre_mm")
    marker = (observation_field(obs, "exit_marker_mm")
              + observation_field(obs, "exit_marker_step_mm"))
    radius = float(observation_field(obs, "radius_mm")[0])
    away = centre - marker
    target = marker + radius * away / np.linalg.norm(away)
    move = target - centre
    length = float(np.linalg.norm(move))
    if length > MAX_CENTRE_MOVE_MM:
        move *= MAX_CENTRE_MOVE_MM / length
    action = np.zeros(4 if len(obs) == GRASP_OBSERVATION_SIZE else 2, dtype=np.float32)
    action[:2] = move
    return action
