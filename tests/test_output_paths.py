"""Outputs are checked before any work: an output that is a folder (plan-stitch's .npz
beside --json included), an output naming an input (the scenario, the --from-result file or
its stored result), two outputs naming one file, and a foreign OUT.npz beside plan-stitch's
--json are refused in one line naming the file (exit 2); the files are left as they were."""

import shutil
from pathlib import Path

import pytest

import stitchsim.planning.plan_stitch as plan_stitch_module
import stitchsim.planning.runner as runner
from stitchsim.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_work(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the work started before the outputs were checked")

    monkeypatch.setattr(runner, "run_plan", refuse)
    monkeypatch.setattr(plan_stitch_module, "plan_stitch", refuse)


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "block_3x10.toml"
    shutil.copy(ROOT / "scenarios/block_3x10.toml", path)
    return path


def _refused(capsys, argv, *names):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    for name in names:
        assert str(name) in err[0], err
    return err[0]


def test_json_naming_the_scenario_is_refused(no_work, scenario, capsys):
    before = scenario.read_bytes()
    line = _refused(capsys, ["run", str(scenario), "--json", str(scenario)], scenario)
    assert "input" in line and scenario.read_bytes() == before


def test_json_naming_the_from_result_file_is_refused(no_work, scenario, tmp_path, capsys):
    stored = tmp_path / "r.json"
    stored.write_text('{"result_file": "r.npz"}')
    npz = tmp_path / "r.npz"
    npz.write_bytes(b"not touched")
    for out in (stored, npz):
        line = _refused(capsys, ["feasibility", str(scenario), "--from-result", str(stored),
                                 "--json", str(out)], out)
        assert "--from-result" in line
    assert stored.read_text() == '{"result_file": "r.npz"}'
    assert npz.read_bytes() == b"not touched"


def test_two_outputs_naming_one_file_are_refused(no_work, scenario, tmp_path, capsys):
    out = tmp_path / "out.json"
    line = _refused(capsys, ["feasibility", str(scenario), "--json", str(out),
                             "--trajectory", str(tmp_path / "." / "out.json")], "out.json")
    assert "--json" in line and "--trajectory" in line and not out.exists()


def test_plan_stitch_npz_beside_json_that_is_a_folder(no_work, scenario, tmp_path, capsys):
    (tmp_path / "plan.npz").mkdir()
    _refused(capsys, ["plan-stitch", str(scenario), "--json", str(tmp_path / "plan.json")],
             tmp_path / "plan.npz", "directory")
    assert not (tmp_path / "plan.json").exists()


def test_plan_stitch_never_overwrites_a_foreign_npz_beside_json(no_work, scenario, tmp_path,
                                                                 capsys):
    foreign = tmp_path / "plan.npz"
    foreign.write_bytes(b"someone else's data")
    _refused(capsys, ["plan-stitch", str(scenario), "--json", str(tmp_path / "plan.json")],
             foreign, "not a stitchsim result")
    assert foreign.read_bytes() == b"someone else's data"


def test_plan_stitch_replaces_its_own_stored_result(scenario, tmp_path, monkeypatch):
    """A stored result beside --json (one a former plan-stitch wrote) is no reason to stop."""
    from stitchsim.cli import check_paths
    from tests.render_support import stored_3x10

    shutil.copy(stored_3x10(str(tmp_path)), tmp_path / "plan.npz")

    class Args:
        scenario = str(tmp_path / "block_3x10.toml")
        json = str(tmp_path / "plan.json")

    check_paths("plan-stitch", Args())  # no InputError
