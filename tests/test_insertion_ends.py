"""What ended an insertion is said, never guessed: a tear is a physical event with its own
test (material left over the tip), a numerical failure stays one, a tip that leaves the
tissue is never a tear."""

import numpy as np
import pytest

from stitchsim.errors import ConvergenceError, InsertionEnded
from stitchsim.insertion import NeedleTissue, execute, simulate
from stitchsim.insertion import loop as loop_module
from stitchsim.insertion.loop import layer_above_mm
from stitchsim.planning.planners import OpenLoopPlanner, make_plan
from stitchsim.results import load_result, save_result
from stitchsim.scenario import load_scenario, scenario_from_dict


def small_block():
    return scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0,
                                          "thickness_mm": 8.0, "needle_spacing_mm": 1.25},
                               "needle": {"step_rad": 0.16}}, "small")


def _fail_near_surface(monkeypatch, depth_mm: float, after: int = 6):
    """Every equilibrium past the first ``after`` track points whose newest track point
    lies within depth_mm of the top edge fails, as a solver would (a ConvergenceError)."""
    real = loop_module.solve_equilibrium

    def failing(tissue, state, track, *args, **kwargs):
        if (len(track.points) > after
                and tissue.scenario.tissue.height_mm - track.points[-1][1] < depth_mm):
            raise ConvergenceError("injected: Newton did not converge")
        return real(tissue, state, track, *args, **kwargs)

    monkeypatch.setattr(loop_module, "solve_equilibrium", failing)


def test_a_clean_insertion_ends_in_an_exit_and_says_so():
    result = simulate(load_scenario("scenarios/block_3x10.toml"))
    assert result.end_reason == "exit" and result.end_message == ""
    assert result.to_dict()["end_reason"] == "exit"


def test_a_late_numerical_failure_on_a_thin_object_is_not_a_tear(monkeypatch, tmp_path):
    # the 3x10 object's track runs about 1 mm under the surface: a solver failure there
    # used to end the insertion as a "tear", i.e. as an exit
    _fail_near_surface(monkeypatch, 1.0)
    result = simulate(load_scenario("scenarios/block_3x10.toml"))
    assert result.end_reason == "numerical_failure"
    assert "injected: Newton did not converge" in result.end_message
    assert "not a tear" in result.end_message
    assert result.to_dict()["end_reason"] == "numerical_failure"
    # and the stored result keeps it
    path = tmp_path / "r.npz"
    save_result(result, path)
    again = load_result(path)
    assert again.end_reason == "numerical_failure" and again.end_message == result.end_message


def test_the_tear_test_is_the_material_left_over_the_tip():
    tissue = NeedleTissue(small_block())
    state = tissue.initial_state()
    H = tissue.scenario.tissue.height_mm
    # undeformed: the layer over a point is its depth
    assert layer_above_mm(tissue, state, np.array([20.0, H - 0.7])) == pytest.approx(0.7)
    assert layer_above_mm(tissue, state, np.array([20.0, H - 0.1])) == pytest.approx(0.1)


def test_a_trial_that_leaves_the_tissue_is_not_turned_into_a_tear(monkeypatch):
    scenario = load_scenario("scenarios/block_3x10.toml")
    path = make_plan(scenario, OpenLoopPlanner())
    H = scenario.tissue.height_mm
    real = loop_module._check_inside

    def leaving(tip, width, step, source):
        if step > 5 and H - tip[1] < 1.0:  # late, near the surface (not the entry)
            raise InsertionEnded("left_tissue", f"{source}: step {step}: injected exit "
                                 "through a side")
        real(tip, width, step, source)

    monkeypatch.setattr(loop_module, "_check_inside", leaving)
    with pytest.raises(InsertionEnded, match="injected exit") as info:
        execute(path, scenario)
    assert info.value.outcome == "left_tissue"


def test_a_pose_step_whose_first_trial_fails_raises_the_failure_not_a_type_error(
        monkeypatch):
    scenario = load_scenario("scenarios/block_3x10.toml")
    path = make_plan(scenario, OpenLoopPlanner())
    real = loop_module.find_new_tip
    H = scenario.tissue.height_mm

    def failing(tissue, state, turn_new, *args, **kwargs):
        tip = real(tissue, state, turn_new, *args, **kwargs)
        # a late cut step's first trial (not the entry, not the creep)
        if len(state.track.points) > 5 and H - tip[1] < 1.5 and not args and not kwargs:
            raise ConvergenceError("injected: new tip point not found")
        return tip

    monkeypatch.setattr(loop_module, "find_new_tip", failing)
    with pytest.raises(ConvergenceError, match="injected"):
        execute(path, scenario)


@pytest.mark.parametrize("after", [2, 3])
def test_a_failure_next_to_the_entry_is_raised_not_an_exit_at_the_entry(monkeypatch, after):
    """A step that fails while the needle has not yet been deeper than the tear zone (the
    entry's wound) raises: it used to end the insertion, with the entry as its "exit"
    (2R = 17.76 mm off; the 3x10 object at half the step and track spacing did that)."""
    _fail_near_surface(monkeypatch, 1.0, after=after)
    from stitchsim.resolution import refined

    half_step = refined(load_scenario("scenarios/block_3x10.toml"), 1, "path")
    assert half_step.needle.step_rad == 0.04
    with pytest.raises(ConvergenceError, match="injected"):
        simulate(half_step)
