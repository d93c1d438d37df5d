"""plan-stitch checks a plan that meets the tolerance on the next finer model: a plan that
misses there is not met, the next least invasive candidate is tried, and a plan no finer
model holds is said to be one. The insertions are stand-ins (their exit errors and grasp
forces are set), so the choice is what is tested; the physics of the check is the slow
test at the end."""

from types import SimpleNamespace

import pytest

import stitchsim.planning.plan_stitch as plan_stitch_module
from stitchsim.planning.plan_stitch import check_on_finer, grasp_candidates, plan_stitch
from stitchsim.resolution import refined
from stitchsim.scenario import load_scenario
from stitchsim.studies.table1 import table1

SCENARIO = "scenarios/block_3x10.toml"


def _insertion(exit_error_mm: float, grasp_force_N: float, tag: str):
    """What plan_stitch reads of an insertion: exit error, grasp force, stretch, the path."""
    load = SimpleNamespace(peak_grasp_force_N=grasp_force_N, max_principal_stretch=1.1,
                           to_dict=dict)
    return SimpleNamespace(exit_error_mm=exit_error_mm, tissue_load=load, plan="open-loop",
                           path=SimpleNamespace(tag=tag, to_dict=dict), end_reason="exit")


@pytest.fixture
def stand_ins(monkeypatch):
    """The aim rule misses on centre motion alone (0.8 mm); the three grasp candidates
    meet the tolerance with peak forces 0.5 / 0.7 / 0.9 N; ``on_finer`` sets what each
    candidate's plan gives on the finer model (by grasp position, mm)."""
    scenario = load_scenario(SCENARIO)
    positions = [spec.position_mm for spec in grasp_candidates(scenario)]
    forces = dict(zip(positions, (0.5, 0.7, 0.9), strict=True))
    on_finer: dict[float, float] = {}
    executed: list[tuple[str, float]] = []

    def simulate(s, planner=None, **kwargs):
        if s.grasp is None:
            return _insertion(0.8, 0.0, "centre")
        return _insertion(0.0, forces[s.grasp.position_mm], str(s.grasp.position_mm))

    def execute(path, s, name="path", **kwargs):
        position = float(path.tag)
        executed.append((path.tag, s.tissue.track_spacing_mm))
        return _insertion(on_finer[position], forces[position], path.tag)

    monkeypatch.setattr(plan_stitch_module, "simulate", simulate)
    monkeypatch.setattr(plan_stitch_module, "execute", execute)
    return SimpleNamespace(scenario=scenario, positions=positions, on_finer=on_finer,
                           executed=executed)


def test_a_plan_that_misses_on_the_finer_model_gives_way_to_the_next_candidate(stand_ins):
    first, second, third = stand_ins.positions
    stand_ins.on_finer.update({first: 0.2, second: 0.01, third: 0.0})
    plan = plan_stitch(stand_ins.scenario, centre_insertions=0)
    assert plan.met and plan.check == "track"
    assert plan.chosen.grasp.position_mm == second
    assert plan.chosen.on_finer_mm == 0.01 and plan.chosen.holds_on_finer
    missed = next(o for o in plan.tried if o.grasp and o.grasp.position_mm == first)
    assert missed.meets_tolerance and missed.holds_on_finer is False
    assert not missed.acceptable and missed.on_finer_mm == 0.2
    # the least invasive first, and no further than the first that holds; on the track
    # zones refined (0.3125 mm), the scenario's step
    track = refined(stand_ins.scenario, 1, "track").tissue.track_spacing_mm
    assert stand_ins.executed == [(str(first), track), (str(second), track)]
    assert plan.insertions == 1 + 3 + 2
    data = plan.to_dict()
    assert data["on_finer_mm"] == 0.01 and data["holds_on_finer"] is True
    assert "on the finer model 0.2000 mm" in missed.line()


def test_a_plan_no_finer_model_holds_is_not_met_and_says_so(stand_ins):
    stand_ins.on_finer.update(dict.fromkeys(stand_ins.positions, 0.3))
    plan = plan_stitch(stand_ins.scenario, centre_insertions=0, grasp_insertions=0)
    assert not plan.met
    assert plan.chosen.grasp.position_mm == stand_ins.positions[0]  # the least invasive
    assert "not on the finer model (track refined): 0.3000 mm" in plan.reason


def test_without_the_check_the_least_invasive_plan_is_chosen_unexecuted(stand_ins):
    stand_ins.on_finer.update(dict.fromkeys(stand_ins.positions, 0.3))
    plan = plan_stitch(stand_ins.scenario, centre_insertions=0, check=None)
    assert plan.met and plan.chosen.grasp.position_mm == stand_ins.positions[0]
    assert plan.chosen.holds_on_finer is None and stand_ins.executed == []


def test_an_unknown_check_is_refused_before_any_insertion(stand_ins):
    with pytest.raises(ValueError, match="refine"):
        plan_stitch(stand_ins.scenario, check="nonsense")
    assert stand_ins.executed == []


def test_table1_takes_the_counter_traction_plan_plan_stitch_would(monkeypatch):
    """Table 1's counter-traction column: the least invasive candidate that holds on the
    finer model of the check: the table's own refinement where it has one, else
    plan-stitch's (stand-in insertions)."""
    import dataclasses

    import stitchsim.studies.table1 as table1_module
    from stitchsim.planning.plan_stitch import Outcome

    scenario = load_scenario(SCENARIO)
    positions = [spec.position_mm for spec in grasp_candidates(scenario)]
    forces = dict(zip(positions, (0.5, 0.7, 0.9), strict=True))
    on_finer = dict(zip(positions, (0.2, 0.01, 0.0), strict=True))
    checked: list[tuple[float, str]] = []

    def run_job(job):
        if job.candidate is not None:
            position = job.candidate.grasp.position_mm
            checked.append((position, job.check))
            return dataclasses.replace(job.candidate, on_finer_mm=on_finer[position],
                                       holds_on_finer=on_finer[position] <= 0.05), "", None
        if job.grasp is not None:
            return Outcome(f"grasp at {job.grasp.position_mm}", 0.0, 1, True, job.grasp,
                           forces[job.grasp.position_mm],
                           result=_insertion(0.0, forces[job.grasp.position_mm], "")), "", None
        return _insertion(1.0, 0.0, ""), "", None

    monkeypatch.setattr(table1_module, "_run_job", run_job)
    (row,) = table1({"3x10": scenario}, workers=1)
    assert row.countertraction.grasp.position_mm == positions[1]
    assert checked == [(positions[0], "track"), (positions[1], "track")]
    checked.clear()
    (row,) = table1({"3x10": scenario}, workers=1, check=None)
    assert row.countertraction.grasp.position_mm == positions[0] and checked == []
    # with a refinement the candidates are checked on the table's own finer model, so the
    # chosen plan's on-finer figure is its check's (no run apart)
    checked.clear()
    (row,) = table1({"3x10": scenario}, workers=1, refine="background")
    assert row.countertraction.grasp.position_mm == positions[1]
    assert checked == [(positions[0], "background"), (positions[1], "background")]
    assert row.on_finer_mm["countertraction"] == 0.01
    # a check named apart from the refinement: the chosen plan is also run on the table's
    # own finer model, and that is its on-finer figure
    checked.clear()
    (row,) = table1({"3x10": scenario}, workers=1, refine="background", check="track")
    assert row.countertraction.grasp.position_mm == positions[1]
    assert checked == [(positions[0], "track"), (positions[1], "track"),
                       (positions[1], "background")]
    assert row.on_finer_mm["countertraction"] == 0.01
    checked.clear()
    (row,) = table1({"3x10": scenario}, workers=1, refine="track")
    assert checked == [(positions[0], "track"), (positions[1], "track")]


@pytest.mark.slow  # 130 s
def test_the_4x10_counter_traction_plan_holds_on_the_track_refined_model():
    """The plan the product gives for 4x10 (plan-stitch's and Table 1's: the least invasive
    grasp that holds), made at the default resolution and executed on the track zones
    halved, meets 0.05 mm there too, and Table 1 with that refinement takes the same."""
    scenario = load_scenario("scenarios/block_4x10.toml")
    plan = plan_stitch(scenario, centre_insertions=0, grasp_insertions=0)
    assert plan.met and plan.chosen.grasp is not None
    assert plan.chosen.exit_error_mm <= 0.05 and plan.chosen.on_finer_mm <= 0.05
    (row,) = table1({"4x10": scenario}, workers=1, refine="track")
    assert row.countertraction.grasp.position_mm == plan.chosen.grasp.position_mm
    assert row.on_finer_mm["countertraction"] == pytest.approx(plan.chosen.on_finer_mm,
                                                               abs=1e-12)


@pytest.mark.slow  # 40 s
def test_a_grasp_that_holds_with_the_path_refined_can_miss_with_both_spacings_halved():
    """The check's model matters, so ``table1 --refine spacings`` checks on its own finer
    model: 5x10's grasp 6 mm outside the exit meets 0.05 mm at the default (0.0027 mm
    measured) and with the needle's path refined (0.0005 mm), not with both spacings
    halved (0.0600 mm)."""
    scenario = load_scenario("scenarios/block_5x10.toml")
    far = grasp_candidates(scenario)[-1]
    assert far.position_mm == pytest.approx(8.62)
    outcome = plan_stitch_module.grasp_outcome(scenario, far)
    assert outcome.meets_tolerance
    assert check_on_finer(scenario, outcome, refine="track").holds_on_finer
    halved = check_on_finer(scenario, outcome, refine="spacings")
    assert not halved.holds_on_finer and halved.on_finer_mm > 0.05


def test_a_centre_plan_that_misses_on_the_finer_model_is_made_again_there(monkeypatch):
    """The aim rule meets the tolerance at the scenario's resolution but not on the finer
    model: it is made again on the finer model, executed on the model finer again, and
    taken where it holds there; the optimiser (which works at the scenario's resolution)
    and the grasp candidates are not run."""
    scenario = load_scenario(SCENARIO)
    track = [refined(scenario, k, "track").tissue.track_spacing_mm for k in (0, 1, 2)]
    made = {track[0]: 0.003, track[1]: 0.004}  # the aim rule's exit error per model
    executed_on = {track[1]: 0.07, track[2]: 0.02}  # a plan executed on the finer models
    calls: list[tuple[str, float]] = []

    def simulate(s, planner=None, **kwargs):
        assert s.grasp is None, "no grasp candidate is needed"
        calls.append(("plan", s.tissue.track_spacing_mm))
        return _insertion(made[s.tissue.track_spacing_mm], 0.0, "centre")

    def execute(path, s, name="path", **kwargs):
        calls.append(("execute", s.tissue.track_spacing_mm))
        return _insertion(executed_on[s.tissue.track_spacing_mm], 0.0, "centre")

    monkeypatch.setattr(plan_stitch_module, "simulate", simulate)
    monkeypatch.setattr(plan_stitch_module, "execute", execute)
    plan = plan_stitch(scenario)
    assert calls == [("plan", track[0]), ("execute", track[1]), ("plan", track[1]),
                     ("execute", track[2])]
    assert plan.met and plan.chosen.grasp is None
    assert plan.chosen.strategy == "centre only, aim rule on the finer model (track refined)"
    assert plan.chosen.exit_error_mm == 0.004 and plan.chosen.on_finer_mm == 0.02
    assert [o.holds_on_finer for o in plan.tried] == [False, True]
    assert plan.insertions == 4

    executed_on[track[2]] = 0.06  # the plan made on the finer model misses once more
    calls.clear()
    with pytest.raises(AssertionError, match="no grasp candidate"):
        plan_stitch(scenario)  # so the counter-traction candidates come next
