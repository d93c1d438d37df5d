"""Eq. 10's new tip point is a root of it ahead of the last tip: never the starting guess,
never the root behind (the track point before the last tip)."""

import numpy as np
import pytest

from stitchsim.errors import ConvergenceError
from stitchsim.insertion import NeedleTissue
from stitchsim.insertion.tip import find_new_tip
from stitchsim.scenario import scenario_from_dict


def small_block():
    return scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0,
                                          "thickness_mm": 8.0, "needle_spacing_mm": 1.25},
                               "needle": {"step_rad": 0.16}}, "small")


def test_a_non_finite_residual_is_no_tip_point():
    # eq. 11's guess is inside the tissue; with a non-finite field LM cannot start and
    # the guess must not come back as the new tip
    tissue = NeedleTissue(small_block())
    state = tissue.initial_state()
    broken = type(state)(**{**state.__dict__, "d_free": np.full_like(state.d_free, np.nan)})
    turn = state.turn_rad + tissue.turn * tissue.step_angle
    with pytest.raises(ConvergenceError, match="eq. 10"):
        find_new_tip(tissue, broken, turn)


def test_a_guess_outside_the_tissue_gives_a_root_not_the_guess():
    # LM's first evaluation is refused there (no shape functions): the root is found with
    # the trials kept in the block, and it satisfies eq. 10
    tissue = NeedleTissue(small_block())
    state = tissue.initial_state()
    far = np.array([-30.0, 60.0])
    turn = state.turn_rad + 0.01
    tip = find_new_tip(tissue, state, turn, guess=far)
    assert not np.array_equal(tip, far)
    u = tissue.displacement_function(state.d_free)(tip[None, :])[0]
    assert np.linalg.norm(tip + u - state.centre) == pytest.approx(tissue.radius, abs=1e-8)
    assert np.linalg.norm(tip - state.track.points[-1]) == pytest.approx(
        tissue.radius * 0.01, abs=1e-8)


def test_the_tip_never_turns_back_onto_the_track():
    """Eq. 10 has a root behind the last tip: the track point before it lies on the circle
    at distance IS as well. On 3x10 at half the step, where the strip near the entry is
    rotated and sunk by millimetres, the search used to return it at step 4 (the step-2
    point again), and step 5 then failed on dependent track constraints."""
    from stitchsim.insertion import simulate
    from stitchsim.resolution import refined
    from stitchsim.scenario import load_scenario

    half_step = refined(load_scenario("scenarios/block_3x10.toml"), 1, "path")
    result = simulate(half_step)
    assert result.end_reason == "exit"
    track = result.track_reference_mm
    segments = np.diff(track, axis=0)
    # every cut goes on: consecutive segments turn by much less than a right angle
    turning = np.einsum("ij,ij->i", segments[1:], segments[:-1])
    assert np.all(turning > 0)
    gaps = np.linalg.norm(track[:, None] - track[None], axis=-1)
    assert gaps[np.triu_indices(len(track), 1)].min() > 0.1
