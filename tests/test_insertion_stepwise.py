"""The insertion loop one step at a time (``InsertionLoop.steps``, ``StepwiseInsertion``,
``CommandedPose``) against ``simulate``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stitchsim.insertion import simulate
from stitchsim.insertion.problem import NeedleTissue
from stitchsim.insertion.result import InsertionResult
from stitchsim.insertion.state import InsertionState
from stitchsim.insertion.stepwise import CommandedPose, StepwiseInsertion
from stitchsim.scenario import load_scenario

BLOCK_10X10 = Path(__file__).resolve().parents[1] / "scenarios" / "block_10x10.toml"


def test_stepping_a_held_centre_is_the_unplanned_insertion_bit_for_bit():
    scenario = load_scenario(BLOCK_10X10)
    expected = simulate(scenario)
    tissue = NeedleTissue(scenario)
    insertion = StepwiseInsertion(tissue, CommandedPose(tissue.centre0))
    states = []
    while not insertion.done:
        outcome = insertion.advance()
        if isinstance(outcome, InsertionState):
            states.append(outcome)
    result = insertion.result
    assert isinstance(outcome, InsertionResult) and outcome is result
    # one state per accepted cut and creep step, in order
    assert [s.n_steps for s in states] == sorted(s.n_steps for s in states)
    assert states[-1].n_steps <= len(result.steps)
    assert result.exit_error_mm == expected.exit_error_mm
    np.testing.assert_array_equal(result.exit_point_mm, expected.exit_point_mm)
    assert len(result.steps) == len(expected.steps)
    for ours, theirs in zip(result.steps, expected.steps, strict=True):
        np.testing.assert_array_equal(ours.centre_mm, theirs.centre_mm)
        np.testing.assert_array_equal(ours.tip_deformed_mm, theirs.tip_deformed_mm)
        np.testing.assert_array_equal(ours.needle_force_N, theirs.needle_force_N)
    with pytest.raises(RuntimeError, match="already ended"):
        insertion.advance()


def test_the_commanded_centre_is_read_inside_each_step():
    scenario = load_scenario(BLOCK_10X10)
    tissue = NeedleTissue(scenario)
    driver = CommandedPose(tissue.centre0)
    insertion = StepwiseInsertion(tissue, driver)
    first = insertion.advance()
    np.testing.assert_array_equal(first.centre, tissue.centre0)
    driver.centre_mm = driver.centre_mm + [-0.3, -0.1]
    second = insertion.advance()
    np.testing.assert_allclose(second.centre, tissue.centre0 + [-0.3, -0.1], atol=1e-12)
    assert second.n_steps == first.n_steps + 1
    assert insertion.state is second and not insertion.done
