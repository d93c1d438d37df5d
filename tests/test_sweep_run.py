"""Running sweeps: same rows on every backend, failures are rows, robot check, plots."""

from __future__ import annotations

import pytest

from stitchsim.cli import main
from stitchsim.sweep.plot import plot_sweep
from stitchsim.sweep.spec import load_sweep_spec
from tests.sweep_support import read_rows, run_cli, without_timing, write_spec

GRID = """
[[axis]]
field = "tissue.height_mm"
values = [25.0, 30.0]
[[axis]]
field = "bite.centre_x_mm"
values = [20.0, 25.0]
"""


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """The GRID spec and its rows with one local worker: (spec path, rows)."""
    folder = tmp_path_factory.mktemp("grid")
    spec = write_spec(folder, GRID)
    out = folder / "w1.csv"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1", "--quiet"]) == 0
    rows = read_rows(out)
    reference = without_timing(rows)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert {(r["tissue.height_mm"], r["bite.centre_x_mm"]) for r in rows} == {
        ("25.0", "20.0"), ("25.0", "25.0"), ("30.0", "20.0"), ("30.0", "25.0")}
    assert all(float(r["wall_time_s"]) > 0 for r in rows)
    # the exit error depends on the swept values (the axes reach the scenario)
    assert len({r["exit_error_mm"] for r in rows}) == 4
    return spec, reference


def test_two_local_workers_give_the_same_rows(grid, tmp_path, capsys):
    spec, reference = grid
    out = tmp_path / "w2.csv"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "2"]) == 0
    assert "0 failed, 4 ok" in capsys.readouterr().out
    rows = read_rows(out)
    assert len(rows) == 4 and without_timing(rows) == reference


@pytest.mark.slow  # 7 s
def test_dask_local_gives_the_same_rows(grid, tmp_path):
    pytest.importorskip("distributed")
    spec, reference = grid
    out = tmp_path / "dask.csv"
    # in a child process: Dask's scheduler threads must not live on in the test process
    done = run_cli(str(spec), "-o", str(out), "--dask", "local", "--workers", "2")
    assert done.returncode == 0, done.stderr
    assert "0 failed, 4 ok" in done.stdout
    rows = read_rows(out)
    assert len(rows) == 4 and without_timing(rows) == reference


def test_a_variant_that_cannot_converge_is_a_failed_row(tmp_path, capsys):
    spec = write_spec(tmp_path, '[[axis]]\nfield = "solver.max_newton_iterations"\n'
                                "values = [1, 30]\n")
    out = tmp_path / "r.csv"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert "1 failed, 1 ok" in printed
    rows = {r["solver.max_newton_iterations"]: r for r in read_rows(out)}
    assert rows["1"]["status"] == "failed"
    assert rows["1"]["error"].startswith("ConvergenceError: ")
    assert rows["1"]["exit_error_mm"] == ""
    assert rows["1"]["variant_id"] in printed
    assert rows["30"]["status"] == "ok" and rows["30"]["error"] == ""
    assert float(rows["30"]["exit_error_mm"]) > 0
    # each end is said in its row and counted apart in the summary
    assert rows["1"]["end_reason"] == "numerical_failure"
    assert rows["30"]["end_reason"] == "exit"
    assert ("insertions ended: 1 exits, 0 tears, 0 left tissue, 0 no exit, "
            "1 numerical failures") in printed


def test_robot_check_columns(tmp_path):
    spec = write_spec(tmp_path, "feasibility = true\n" + '[[axis]]\nfield = '
                      '"bite.centre_x_mm"\nvalues = [25.0]\n')
    out = tmp_path / "r.csv"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1", "--quiet"]) == 0
    (row,) = read_rows(out)
    assert row["status"] == "ok", row["error"]
    assert row["feasibility"] in ("feasible", "infeasible")
    assert (row["feasibility_reason"] == "") == (row["feasibility"] == "feasible")
    assert float(row["task_time_s"]) > float(row["wall_time_s"]) > 0


def test_plots_from_rows(tmp_path):
    pytest.importorskip("matplotlib")
    spec = load_sweep_spec(write_spec(tmp_path, "feasibility = true\n"
                                      'planners = ["none", "open-loop"]\n' + GRID))
    rows = []
    for i, v in enumerate(spec.variants):
        ok = i != 3
        rows.append({"variant_id": v.variant_id, "planner": v.planner,
                     **{k: repr(x) for k, x in v.axis_values.items()},
                     "status": "ok" if ok else "failed",
                     "exit_error_mm": repr(0.1 * i) if ok else "",
                     "feasibility": ("feasible" if i % 2 else "infeasible") if ok else ""})
    rows.append({**rows[0], "variant_id": "not-in-this-spec", "exit_error_mm": "99.0"})
    paths = plot_sweep(spec, rows, tmp_path / "plots")
    assert [p.name for p in paths] == ["exit_error_vs_tissue_height_mm.png",
                                       "exit_error_vs_bite_centre_x_mm.png",
                                       "feasibility_map.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
