"""The results file: rows survive a killed sweep, --resume completes it without duplicates."""

from __future__ import annotations

import os
import subprocess
import time

import pytest

from stitchsim.cli import main
from stitchsim.errors import InputError
from stitchsim.sweep.spec import load_sweep_spec
from stitchsim.sweep.table import ResultsFile
from tests.sweep_support import cli_command, cli_env, read_rows, write_spec

TEN = """
[[axis]]
field = "tissue.height_mm"
values = [25.0, 30.0]
[[axis]]
field = "bite.centre_x_mm"
values = [19.0, 21.0, 23.0, 25.0, 27.0]
"""
TWO = '[[axis]]\nfield = "bite.centre_x_mm"\nvalues = [20.0, 25.0]\n'


def _data_lines(path) -> list[str]:
    return path.read_text().splitlines()[1:] if path.exists() else []


def test_killed_sweep_keeps_its_rows_and_resume_completes_it(tmp_path, capsys):
    spec_path = write_spec(tmp_path, TEN)
    spec = load_sweep_spec(spec_path)
    out = tmp_path / "r.csv"
    proc = subprocess.Popen(cli_command(str(spec_path), "-o", str(out), "--workers", "1"),
                            env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 90
        while len(_data_lines(out)) < 2 and proc.poll() is None:
            assert time.monotonic() < deadline, "no rows written"
            time.sleep(0.05)
        proc.terminate()
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = out.read_text()
    lines = before.splitlines()
    assert 2 <= len(lines) - 1 < 10, "the sweep finished before it was killed"
    assert before.endswith("\n") and sum(line.startswith("variant_id,") for line in lines) == 1
    width = len(lines[0].split(","))
    assert all(len(line.split(",")) == width for line in lines)  # whole rows only

    assert main(["sweep", str(spec_path), "-o", str(out), "--resume", "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert f"{len(lines) - 1} variants already in" in printed
    after = out.read_text()
    assert after.startswith(before)  # the finished rows are kept as they were
    rows = read_rows(out)
    ids = [r["variant_id"] for r in rows]
    assert sorted(ids) == sorted(v.variant_id for v in spec.variants)  # each exactly once
    assert {r["status"] for r in rows} == {"ok"}
    assert sum(line.startswith("variant_id,") for line in after.splitlines()) == 1


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished two-variant sweep: (spec path, results path, file contents)."""
    folder = tmp_path_factory.mktemp("finished")
    spec_path = write_spec(folder, TWO)
    out = folder / "r.csv"
    assert main(["sweep", str(spec_path), "-o", str(out), "--workers", "2", "--quiet"]) == 0
    return spec_path, out, out.read_bytes()


def test_resume_of_a_finished_sweep_runs_nothing(finished, capsys):
    spec_path, out, contents = finished
    assert main(["sweep", str(spec_path), "-o", str(out), "--resume"]) == 0
    assert "2 variants already in" in capsys.readouterr().out
    assert out.read_bytes() == contents


def test_resume_drops_a_partial_last_line(finished, capsys):
    spec_path, out, contents = finished
    out.write_bytes(contents + contents.splitlines(keepends=True)[1][:20])  # a cut row
    assert main(["sweep", str(spec_path), "-o", str(out), "--resume"]) == 0
    assert "dropped a partial last line" in capsys.readouterr().out
    assert out.read_bytes() == contents


def test_existing_output_needs_resume(finished, capsys):
    spec_path, out, contents = finished
    assert main(["sweep", str(spec_path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists; pass --resume" in err[0]
    assert out.read_bytes() == contents


def test_resume_refuses_another_specs_file(finished, tmp_path, capsys):
    spec_path, out, contents = finished
    other = write_spec(tmp_path, "feasibility = true\n" + TWO)  # adds robot columns
    assert main(["sweep", str(other), "-o", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "are not this spec's" in err[0]
    assert out.read_bytes() == contents


@pytest.mark.parametrize("content", [
    b"notes about a sweep\nwritten by hand, no newline at the end",
    b"\xff\xfe\x00binary",
    b"variant_id,status\nabc,ok\nde",
    None,
], ids=["text", "binary", "other-header", "bad-row"])
def test_resume_never_changes_a_file_it_did_not_write(finished, tmp_path, capsys, content):
    spec_path, out, contents = finished
    if content is None:  # this spec's header, a row of the wrong width, a partial line
        content = contents.splitlines(keepends=True)[0] + b"a,b\n" + b"c,d,e"
    foreign = tmp_path / "foreign.csv"
    foreign.write_bytes(content)
    os.utime(foreign, ns=(1_500_000_000_000_000_000, 1_500_000_000_000_000_000))
    assert main(["sweep", str(spec_path), "-o", str(foreign), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"stitchsim: error: {foreign}: "), err
    if content[:10] != contents[:10]:
        assert "not a sweep results file" in err[0] or "are not this spec's" in err[0]
    assert foreign.read_bytes() == content
    assert foreign.stat().st_mtime_ns == 1_500_000_000_000_000_000


def test_one_sweep_at_a_time_per_file(finished):
    spec_path, out, contents = finished
    columns = tuple(read_rows(out)[0])
    with ResultsFile.open(out, columns, resume=True) as first:
        assert len(first.finished) == 2
        with pytest.raises(InputError, match="another sweep is writing"):
            ResultsFile.open(out, columns, resume=True)
    assert out.read_bytes() == contents


def test_a_sweep_that_cannot_start_leaves_no_file(tmp_path):
    path = tmp_path / "new.csv"
    results = ResultsFile.open(path, ("variant_id", "status"), resume=False)
    results.discard_if_unused()  # e.g. the Dask scheduler was unreachable
    assert not path.exists()
    with ResultsFile.open(path, ("variant_id", "status"), resume=False) as results:
        results.append({"variant_id": "a", "status": "ok"})
        results.discard_if_unused()
    assert path.read_text() == "variant_id,status\na,ok\n"
