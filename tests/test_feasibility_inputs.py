"""`feasibility --from-result` checks that the stored result is of the scenario given, and
the robot check replays the executed path (the creep poses a later step replaced
included), not only the step records."""

import json
from pathlib import Path

import numpy as np
import pytest

import stitchsim.robot.feasibility as feasibility
from stitchsim.cli import main
from stitchsim.robot.stitch import along_path, stitch_from_result
from tests.render_support import stored_3x10, unplanned, unplanned_3x10

ROOT = Path(__file__).resolve().parents[1]


def test_a_result_of_another_scenario_is_refused_before_any_work(tmp_path, capsys):
    stored = stored_3x10(str(tmp_path))
    # the counter-traction 3x10 scenario has the paper 3x10's name, not its physics
    rc = main(["feasibility", str(ROOT / "scenarios/countertraction/block_3x10.toml"),
               "--from-result", str(stored), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert str(stored) in err[0] and "grasp" in err[0]
    rc = main(["feasibility", str(ROOT / "scenarios/block_10x10.toml"), "--from-result",
               str(stored), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "tissue.height_mm: 30.0, not 100.0" in err[0]


def test_a_json_result_of_the_same_name_but_other_physics_is_refused(tmp_path, capsys):
    result = unplanned_3x10()
    path = tmp_path / "r.json"
    path.write_text(json.dumps(result.to_dict()))
    changed = tmp_path / "block_3x10.toml"
    changed.write_text((ROOT / "scenarios/block_3x10.toml").read_text().replace(
        "thickness_mm = 4.5512", "thickness_mm = 4.0"))
    rc = main(["feasibility", str(changed), "--from-result", str(path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "other physics" in err[0] and str(path) in err[0]


def test_the_executed_path_is_replayed_creep_poses_included(monkeypatch):
    result = unplanned("3x10")  # its path has creep poses a later step replaced
    records = stitch_from_result(result, with_loads=True)
    executed = along_path(records, result.path)
    path = result.path
    assert "creep" in path.kind and len(path) > len(result.steps)
    assert len(executed.theta_rad) == len(path) + 1
    # the path's poses (its exit angle, which turns back, held: see the test below)
    assert np.array_equal(executed.theta_rad[1:-1], path.theta_rad[:-1])
    assert np.array_equal(executed.centre_mm[1:], path.centre_mm)
    # every step record's pose is among the executed ones, with its own load
    for k, step in enumerate(result.steps[:-1]):
        row = int(np.flatnonzero(executed.theta_rad == step.theta_rad)[0])
        assert np.array_equal(executed.needle_force_N[row], records.needle_force_N[k + 1])
    # a creep pose that a later step replaced carries the load of the step replacing it
    replaced = [k for k, kind in enumerate(path.kind)
                if kind == "creep" and path.theta_rad[k] not in records.theta_rad]
    assert replaced
    for k in replaced:
        later = next(j for j in range(k + 1, len(path)) if path.theta_rad[j] in records.theta_rad)
        assert np.array_equal(executed.needle_force_N[k + 1], executed.needle_force_N[later + 1])
    seen = {}

    def capture(stitch, block, config, scene=None):
        seen["stitch"] = stitch
        raise RuntimeError("captured")

    monkeypatch.setattr(feasibility, "check_feasibility", capture)
    with pytest.raises(RuntimeError, match="captured"):
        feasibility.check_result_feasibility(result, scene=_FakeScene())
    assert np.array_equal(seen["stitch"].theta_rad, executed.theta_rad)


class _FakeScene:
    """Stands in for the robot scene: the check is captured before it is used."""

    block = None
    config = None


def test_the_replayed_needle_never_turns_back():
    result = unplanned_3x10()
    path = result.path
    turn = np.sign(path.theta_rad[-1] - result.steps[0].theta_rad)
    # the exit point lies behind the last tip here (the surface tents over it): the path's
    # exit angle turns back, the replayed needle does not
    assert turn * (path.theta_rad[-1] - path.theta_rad[-2]) < 0
    executed = along_path(stitch_from_result(result, with_loads=True), path)
    assert np.all(turn * np.diff(executed.theta_rad) >= 0)
    assert executed.theta_rad[-1] == result.steps[-1].theta_rad
    assert np.array_equal(executed.needle_force_N[-1], stitch_from_result(
        result, with_loads=True).needle_force_N[-1])


@pytest.mark.parametrize("option", [["--plan", "open-loop"], ["--plan", "none"],
                                    ["--perturb", "lam=+0.3"], ["--noise-mm", "0.1"],
                                    ["--noise-mm", "0"],
                                    ["--true-tissue", "scenarios/block_3x10.toml"]])
def test_options_that_contradict_a_stored_result_are_refused(tmp_path, capsys, monkeypatch,
                                                             option):
    import stitchsim.planning.runner as runner

    def no_work(*args, **kwargs):
        raise AssertionError("simulated although the options contradict each other")

    monkeypatch.setattr(runner, "run_plan", no_work)
    monkeypatch.setattr(feasibility, "check_feasibility", no_work)
    stored = tmp_path / "r.json"
    stored.write_text("{}")
    rc = main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--from-result",
               str(stored), *option, "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "--from-result" in err[0] and option[0] in err[0]


def test_without_a_stored_result_the_plan_options_still_apply(monkeypatch, capsys):
    import stitchsim.planning.runner as runner

    seen = {}

    def capture(scenario, plan, **kwargs):
        seen.update(plan=plan, noise_mm=kwargs["noise_mm"])
        raise AssertionError("captured")

    monkeypatch.setattr(runner, "run_plan", capture)
    with pytest.raises(AssertionError, match="captured"):
        main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--quiet"])
    assert seen == {"plan": "none", "noise_mm": 0.0}
    with pytest.raises(AssertionError, match="captured"):
        main(["feasibility", str(ROOT / "scenarios/block_3x10.toml"), "--plan", "closed-loop",
              "--noise-mm", "0.2", "--quiet"])
    assert seen == {"plan": "closed-loop", "noise_mm": 0.2}
