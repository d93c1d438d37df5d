"""A robot placement the scene cannot take (an arm base below the floor, a grasper base
inside the table) and an arm file that exists but is no MJCF arm are one line naming the
field or file, exit 2, before any simulation (feasibility, render)."""

from pathlib import Path

import pytest

import stitchsim.planning.runner as runner
from stitchsim.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASE = (ROOT / "scenarios/block_3x10.toml").read_text()
COUNTER = (ROOT / "scenarios/countertraction/block_3x10.toml").read_text()


@pytest.fixture(autouse=True)
def no_simulation(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("simulated before the robot inputs were checked")

    monkeypatch.setattr(runner, "run_plan", refuse)


def _scenario(tmp_path, text, robot):
    path = tmp_path / "s.toml"
    path.write_text(text + "\n" + robot)
    return path


CASES = {
    "base below the floor": (BASE, "[robot]\nbase_offset_mm = [-550.0, -2500.0, -450.0]\n",
                             "below the floor"),
    "grasper inside the table": (COUNTER, "[robot.grasper]\nbase_offset_mm = [50.0, -10.0, "
                                 "100.0]\n", "inside the table"),
    "arm file not MJCF": (BASE, '[robot]\narm_file = "arm.xml"\n', "not an MJCF arm"),
    "arm file without base": (BASE, '[robot]\narm_file = "arm.xml"\n', "no body 'base'"),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("command", ["feasibility", "render"])
def test_bad_robot_inputs_are_refused_before_the_simulation(tmp_path, capsys, case, command):
    text, robot, words = CASES[case]
    if case == "arm file not MJCF":
        (tmp_path / "arm.xml").write_text("this is not XML\n")
    elif case == "arm file without base":
        (tmp_path / "arm.xml").write_text('<mujoco><worldbody><body name="link0">'
                                          '<geom size="0.1"/></body></worldbody></mujoco>\n')
    scenario = _scenario(tmp_path, text, robot)
    argv = (["feasibility", str(scenario), "--quiet"] if command == "feasibility" else
            ["render", str(scenario), "-o", str(tmp_path / "x.png"), "--quiet"])
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert words in err[0]
    if case.startswith("arm file"):
        assert str(tmp_path / "arm.xml") in err[0]
    assert not (tmp_path / "x.png").exists()
