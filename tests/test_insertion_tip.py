"""Eq. 10's new tip point is a root of it, never the starting guess."""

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
