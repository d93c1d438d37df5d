"""The shipped 24-run sample sweep, end to end (slow: several minutes on 2 cores; CI runs it)."""

from __future__ import annotations

import pytest

from stitchsim.cli import main
from stitchsim.planning.names import STITCH_TOL_MM
from tests.sweep_support import ROOT, read_rows

pytestmark = pytest.mark.slow


def test_sample_sweep_runs_all_24_variants(tmp_path, capsys):
    out = tmp_path / "sample.csv"
    spec = ROOT / "scenarios" / "sample_sweep.toml"
    assert main(["sweep", str(spec), "-o", str(out), "--plot", str(tmp_path / "plots")]) == 0
    assert "0 failed, 24 ok" in capsys.readouterr().out
    rows = read_rows(out)
    assert len({r["variant_id"] for r in rows}) == len(rows) == 24
    assert all(r["feasibility"] in ("feasible", "infeasible") for r in rows)
    by_key = {(r["tissue.height_mm"], r["bite.centre_x_mm"], r["planner"]): r for r in rows}
    for (height, bite, planner), row in by_key.items():
        if planner == "open-loop":  # the plan always helps (on thin objects only partly,
            # see THIN_LIMIT in test_planning.py), and on the 10x10 object it meets the
            # planner's tolerance (neo-Hookean: 0.0044-0.0141 mm over the bites)
            unplanned = float(by_key[(height, bite, "none")]["exit_error_mm"])
            assert float(row["exit_error_mm"]) < unplanned
            if height == "100.0":
                assert float(row["exit_error_mm"]) <= STITCH_TOL_MM
    assert (tmp_path / "plots" / "feasibility_map.png").is_file()
