"""`stitchsim demo`'s output folder: created where missing, refused where it is a file."""

from __future__ import annotations

import stitchsim.cli.studies as studies_cli
from stitchsim.cli import main


def test_demo_creates_a_missing_output_folder(tmp_path, monkeypatch):
    seen = []

    def table1(args):
        seen.append((args.json, args.markdown))
        return []

    monkeypatch.setattr(studies_cli, "run_table1", table1)
    out = tmp_path / "a" / "renders"
    assert main(["demo", "--out", str(out), "--no-video", "--quiet"]) == 0
    assert out.is_dir() and seen == [(str(out / "table1.json"), str(out / "table1.md"))]


def test_demo_refuses_an_output_that_is_a_file(tmp_path, capsys):
    out = tmp_path / "renders"
    out.write_text("not a folder")
    assert main(["demo", "--out", str(out), "--no-video", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a folder" in err[0]
    assert out.read_text() == "not a folder"


def test_the_studies_find_the_paper_scenarios_from_any_folder(tmp_path, monkeypatch):
    """Run from a folder without ``scenarios/``, demo, table1, centre-verdict and table2
    default to the scenarios shipped with the package."""
    from stitchsim.cli import build_parser
    from stitchsim.package_data import SCENARIOS_DIR
    from stitchsim.studies.table1 import paper_scenarios

    monkeypatch.chdir(tmp_path)
    parser = build_parser()
    for command in ("demo", "table1", "centre-verdict"):
        folder = parser.parse_args([command]).scenarios
        assert folder == str(SCENARIOS_DIR)
        assert sorted(paper_scenarios(folder)) == ["10x10", "3x10", "4x10", "5x10"]
    assert parser.parse_args(["table2"]).scenario == str(SCENARIOS_DIR / "block_10x10.toml")
