"""The convergence study: Richardson extrapolation, the verdict and its reasons, the refined
scenarios, input checks before any work, and ``stitchsim converge`` end to end on a cheap
block and (slow) on the paper's objects."""

from __future__ import annotations

import json
import math

import pytest

import stitchsim.cli as cli
from stitchsim.errors import InputError
from stitchsim.scenario import load_scenario
from stitchsim.studies.convergence import (
    NEEDLE_ZONE_FAILURE,
    ConvergenceLevel,
    check_levels,
    judge,
    refined,
    resolution_tolerance_mm,
    richardson,
)
from tests.sweep_support import CHEAP_BASE


def level(k: int, exit_mm: float | None, depth_mm: float | None = 6.0,
          failure: str | None = None) -> ConvergenceLevel:
    return ConvergenceLevel(k, 2.5 / 2**k, 0.625 / 2**k, 0.08 / 2**k, 1000 * 4**k, exit_mm,
                            depth_mm, 1.0, failure)


@pytest.fixture(scope="module")
def block():
    return load_scenario("scenarios/block_10x10.toml")


@pytest.mark.parametrize("order", [1.0, 2.0, 3.0])
def test_richardson_recovers_the_limit_and_the_order_of_a_power_law(order):
    limit, c = 1.9, 0.4
    values = [limit + c * h**order for h in (1.0, 0.5, 0.25)]
    fit = richardson(values)
    assert fit.order == pytest.approx(order, abs=1e-12)
    assert fit.estimate_mm == pytest.approx(limit, abs=1e-12)
    assert fit.error_mm == pytest.approx(values[-1] - limit, abs=1e-12)


def test_richardson_without_a_shrinking_difference_keeps_the_finest_value():
    fit = richardson([3.279, 2.725, 2.989])  # the needle zone's non-monotone sequence
    assert fit.order is None
    assert fit.estimate_mm == 2.989
    assert fit.error_mm == pytest.approx(abs(2.989 - 2.725))
    two = richardson([1.9133, 1.9120])
    assert two.order is None and two.error_mm == pytest.approx(0.0013)
    assert math.isinf(richardson([1.0]).error_mm)
    with pytest.raises(ValueError):
        richardson([])


def test_tolerance_is_the_larger_of_50_microns_and_two_percent():
    assert resolution_tolerance_mm(1.0) == 0.05
    assert resolution_tolerance_mm(10.0) == pytest.approx(0.2)
    assert resolution_tolerance_mm(-10.0) == pytest.approx(0.2)


def test_a_converged_study(block):
    study = judge(block, "none", [level(0, 1.9133), level(1, 1.9120)])
    assert study.converged and study.reason == ""
    assert study.default_error_mm == pytest.approx(0.0013)
    assert study.estimate_mm == 1.9120 and study.error_mm == pytest.approx(0.0013)
    assert study.verdict() == "converged: 1.912 \u00b1 0.001 mm"
    data = study.to_dict()
    assert [lv["exit_error_mm"] for lv in data["levels"]] == [1.9133, 1.9120]
    assert {"levels", "converged", "estimate_mm", "error_mm", "order"} <= data.keys()
    json.dumps(data, allow_nan=False)


def test_a_change_over_the_tolerance_is_not_converged_and_says_by_how_much(block):
    study = judge(block, "none", [level(0, 9.39), level(1, 10.458)])
    assert not study.converged
    assert study.range_mm == (9.39, 10.458)
    assert "moved it by 1.068 mm > 0.209 mm" in study.reason
    assert study.verdict().startswith("not converged: the exit error ranges 9.390\u201310.458")


def test_a_grazing_track_is_named_as_the_reason(block):
    study = judge(block, "none", [level(0, 6.6, depth_mm=1.1), level(1, 4.1, depth_mm=0.9)])
    assert not study.converged
    assert "the track runs only 0.90 mm under the surface" in study.reason
    deep = judge(block, "none", [level(0, 6.6), level(1, 4.1)])
    assert "track runs" not in deep.reason


def test_a_fold_inside_the_cells_is_said_whether_or_not_the_figure_converged(block):
    import dataclasses

    def folded(lv, jac):
        return dataclasses.replace(lv, min_subcell_jacobian=jac)

    study = judge(block, "none", [folded(level(0, 4.9099), -0.094), folded(level(1, 4.9076),
                                                                            -0.093)])
    assert study.converged and study.reason == ""
    assert "sub-cell det F -0.094 at level 0" in study.warning
    assert study.verdict().startswith("converged: 4.908 \u00b1 0.002 mm (but the material folds")
    assert study.to_dict()["warning"] == study.warning
    moved = judge(block, "none", [folded(level(0, 10.41), -0.095), level(1, 4.91)])
    assert not moved.converged and "folds inside integration cells" in moved.reason
    sound = judge(block, "none", [folded(level(0, 1.8886), 0.145), level(1, 1.8874)])
    assert sound.warning == "" and sound.verdict() == "converged: 1.887 \u00b1 0.001 mm"


def test_differences_that_do_not_shrink_are_named(block):
    study = judge(block, "none", [level(0, 3.279), level(1, 2.725), level(2, 2.989)])
    assert not study.converged and study.order is None
    assert "(0.554, 0.264 mm) do not shrink monotonically" in study.reason


def test_an_entry_that_does_not_settle_is_named_as_it_is_held(block):
    import dataclasses

    def entry(lv, u_mm):
        return dataclasses.replace(lv, entry_displacement_mm=u_mm)

    # 10x10 under needle-zone halving with the point track (measured): the exit and the
    # entry's displacement
    levels = [entry(level(0, 1.8893), 3.0016), entry(level(1, 1.8323), 2.9014),
              entry(level(2, 1.9341), 3.2275)]
    point = block.with_values(**{"needle.track_hold": "point"})
    study = judge(point, "none", levels, refine="needle-zone")
    assert not study.converged
    assert "does not settle either: it moves 3.002 / 2.901 / 3.228 mm" in study.reason
    assert "point constraint" in study.reason
    # held over the wire's radius (the default), finer than the default's particles there
    wire = judge(block, "none", levels, refine="needle-zone").reason
    assert ("the entry, held over a 0.33 mm radius, finer than the needle zone's 0.625 mm "
            "particles, does not settle either: it moves 3.002 / 2.901 / 3.228 mm") in wire
    held = block.with_values(**{"needle.entry_hold_radius_mm": 0.66})
    wide = judge(held, "none", levels, refine="needle-zone").reason
    assert "held over a 0.66 mm radius, does not settle" in wide
    assert "point constraint" not in wide and "finer than" not in wide
    # an entry that settles (its last change within 0.05 mm) is not a reason
    settled = [entry(level(0, 1.8893), 3.0016), entry(level(1, 1.8323), 2.9314),
               entry(level(2, 1.9341), 2.9100)]
    assert "entry" not in judge(block, "none", settled).reason
    assert judge(block, "none", levels).to_dict()["levels"][2]["entry_displacement_mm"] == 3.2275


def test_a_failed_level_is_not_converged_and_gives_no_estimate(block):
    study = judge(block, "none", [level(0, 1.9), level(1, None, None,
                                                        "material inverted near X=(34,100)")])
    assert not study.converged and study.estimate_mm is None
    assert study.reason == "level 1 failed: material inverted near X=(34,100)"
    assert study.default_error_mm is None and study.range_mm is None
    assert study.verdict() == "not converged: level 1 failed: material inverted near X=(34,100)"


def test_a_finer_svk_needle_zone_failing_at_the_first_step_says_what_to_use_instead(block):
    why = "scenarios/block_10x10.toml: insertion step 1: load step 9: material inverted"
    svk = block.with_values(**{"tissue.material": "svk"})
    study = judge(svk, "none", [level(0, 1.8886), level(1, None, None, why)],
                  refine="needle-zone")
    assert study.reason == f"level 1 failed: {why}; {NEEDLE_ZONE_FAILURE}"
    assert "neo-hookean" in study.reason and "--refine track" in study.reason
    later = judge(svk, "none", [level(0, 1.8886), level(1, None, None, why.replace(
        "step 1:", "step 7:"))])
    assert NEEDLE_ZONE_FAILURE not in later.reason
    neo = judge(block, "none", [level(0, 1.8886), level(1, None, None, why)],
                refine="needle-zone")
    assert neo.reason == f"level 1 failed: {why}"


def test_refined_halves_exactly_the_named_lengths(block):
    assert refined(block, 0) is block
    two = refined(block, 2)
    assert two.tissue.spacing_mm == block.tissue.spacing_mm / 4
    assert two.tissue.needle_spacing_mm == block.tissue.needle_spacing_mm / 4
    assert two.needle.step_rad == block.needle.step_rad / 4
    background = refined(block, 1, "background")
    assert background.tissue.spacing_mm == block.tissue.spacing_mm / 2
    assert background.tissue.needle_spacing_mm == block.tissue.needle_spacing_mm
    assert background.needle.step_rad == block.needle.step_rad
    zone = refined(block, 1, "needle-zone")
    assert zone.tissue.spacing_mm == block.tissue.spacing_mm
    assert zone.tissue.needle_spacing_mm == block.tissue.needle_spacing_mm / 2
    track = refined(block, 2, "track")
    assert track.tissue.track_spacing_mm == block.tissue.track_spacing_mm / 4
    assert (track.tissue.spacing_mm, track.tissue.needle_spacing_mm, track.needle.step_rad
            ) == (block.tissue.spacing_mm, block.tissue.needle_spacing_mm,
                  block.needle.step_rad)
    assert two.tissue.track_spacing_mm == block.tissue.track_spacing_mm / 4
    path = refined(block, 1, "path")
    assert (path.tissue.track_spacing_mm, path.needle.step_rad) == (
        block.tissue.track_spacing_mm / 2, block.needle.step_rad / 2)
    assert path.tissue.needle_spacing_mm == block.tissue.needle_spacing_mm
    with pytest.raises(InputError, match="refine"):
        refined(block, 1, "everything")


@pytest.mark.parametrize("levels, words", [(1, "in [2, 5], got 1"), (6, "in [2, 5], got 6"),
                                           (5, "more than")])
def test_levels_are_checked_before_any_work(block, levels, words):
    with pytest.raises(InputError, match=r"levels") as info:
        check_levels(block, levels)
    assert words in str(info.value)


def test_converge_refuses_bad_levels_in_one_line(tmp_path, capsys, monkeypatch):
    import stitchsim.planning.runner

    def no_work(*args, **kwargs):
        raise AssertionError("the command started a simulation")

    monkeypatch.setattr(stitchsim.planning.runner, "run_plan", no_work)
    path = tmp_path / "small.toml"
    path.write_text(CHEAP_BASE)
    for argv in (["converge", str(path), "--levels", "1"],
                 ["converge", str(path), "--levels", "6"],
                 # level 3 of the 10x10 object needs more than 60 000 particles
                 ["converge", "scenarios/block_10x10.toml", "--levels", "4"]):
        assert cli.main(argv) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and "--levels" in lines[0], lines
    with pytest.raises(SystemExit) as info:
        cli.main(["converge", str(path), "--refine", "x"])
    assert info.value.code == 2 and "--refine: invalid choice" in capsys.readouterr().err


def test_converge_on_a_cheap_block_end_to_end(tmp_path, capsys):
    path = tmp_path / "cheap.toml"
    path.write_text(CHEAP_BASE)
    out = tmp_path / "study.json"
    code = cli.main(["converge", str(path), "--levels", "2", "--refine", "background",
                     "--json", str(out), "--quiet"])
    data = json.loads(out.read_text())
    assert code == (0 if data["converged"] else 1)
    assert [lv["spacing_mm"] for lv in data["levels"]] == [2.5, 1.25]
    assert [lv["needle_spacing_mm"] for lv in data["levels"]] == [1.25, 1.25]
    assert data["levels"][1]["particles"] > data["levels"][0]["particles"]
    assert all(lv["failure"] is None for lv in data["levels"])
    change = abs(data["levels"][1]["exit_error_mm"] - data["levels"][0]["exit_error_mm"])
    assert data["default_error_mm"] == pytest.approx(change)
    stdout = capsys.readouterr().out
    assert data["verdict"] in stdout and "particles" in stdout


@pytest.mark.slow
@pytest.mark.parametrize("name", ["10x10", "5x10", "4x10", "3x10"])
def test_the_paper_objects_converge_under_background_refinement(name):
    from stitchsim.studies.convergence import convergence_study

    study = convergence_study(load_scenario(f"scenarios/block_{name}.toml"), 2,
                              refine="background")
    assert study.converged, study.verdict()
    assert study.default_error_mm <= resolution_tolerance_mm(study.levels[1].exit_error_mm)


@pytest.mark.slow
def test_the_exit_converges_under_track_refinement():
    """The needle zone but for 3 mm before the entry at 0.625 / 0.3125 / 0.15625 mm: the
    changes shrink (held over the wire they alternate in sign: 1.8910 / 1.8750 / 1.8851 mm,
    so no order is fitted; held at points they shrank monotonically) and the last is within
    the tolerance."""
    from stitchsim.studies.convergence import convergence_study

    study = convergence_study(load_scenario("scenarios/block_10x10.toml"), 3, refine="track")
    assert study.converged, study.verdict()
    values = [lv.exit_error_mm for lv in study.levels]
    assert [lv.track_spacing_mm for lv in study.levels] == [0.625, 0.3125, 0.15625]
    first, last = abs(values[1] - values[0]), abs(values[2] - values[1])
    assert last < 0.8 * first, values
    assert first <= resolution_tolerance_mm(values[1])
    assert last <= resolution_tolerance_mm(values[2])


def test_table1_rows_carry_the_resolution_error_and_the_range_where_not_converged():
    from stitchsim.studies.table1 import Table1Row, format_markdown, format_table

    thick = Table1Row("10x10", 1.8886, 0.0001, 1.89, 0.01,
                      finer_mm={"unplanned": 1.8874, "planned": 0.0003,
                                "countertraction": None},
                      on_finer_mm={"planned": 0.0012, "countertraction": None})
    thin = Table1Row("3x10", 10.4087, 3.2, 4.35, 0.01,
                     finer_mm={"unplanned": 4.9099, "planned": None, "countertraction": None},
                     on_finer_mm={"planned": None}, finer_failure="finer:planned: diverged")
    d = thick.to_dict()
    assert d["unplanned_resolution_error_mm"] == pytest.approx(0.0012)
    assert d["planned_resolution_error_mm"] == pytest.approx(0.0002)
    assert d["countertraction_resolution_error_mm"] is None
    assert "unplanned_range_mm" not in d and d["planned_on_finer_mm"] == 0.0012
    t = thin.to_dict()
    assert t["unplanned_range_mm"] == [4.9099, 10.4087]
    assert t["planned_resolution_error_mm"] is None and t["finer_failure"]
    assert t["unplanned_range_reason"] == "it moves 5.499 mm under the halving"
    assert "unplanned_range_reason" not in d
    text, md = format_table([thick, thin]), format_markdown([thick, thin])
    for out in (text, md):
        # a figure that is not converged is its range, never the figure to 0.001 mm
        assert "1.889 \u00b1 0.001" in out and "4.91\u201310.41 \u2020" in out
        thin_line = out.split("\n")[3]
        assert thin_line.lstrip("| ").startswith("3x10") and "10.409" not in thin_line
        assert ("\u2020 3x10 unplanned: not converged, 4.910\u201310.409 mm with both "
                "levels: it moves 5.499 mm under the halving") in out
        assert "3.2000 \u00b1 ?" in out
    assert "planned 0.0012 mm" in md
    json.dumps(t, allow_nan=False)
    plain = Table1Row("10x10", 1.8886, 0.0001, 1.89, 0.01).to_dict()
    assert not any("resolution" in key for key in plain)


def _run(depth_mm=6.0, subcell=0.5, entry_mm=3.0, hold_mm=0.0):
    """What ``Table1Row.range_reason`` reads of an insertion."""
    from types import SimpleNamespace

    needle = SimpleNamespace(radius_mm=8.88, entry_radius_mm=hold_mm)
    tissue = SimpleNamespace(needle_spacing_mm=0.625)
    return SimpleNamespace(scenario=SimpleNamespace(needle=needle, tissue=tissue),
                           track_depth_mm=depth_mm,
                           tissue_load=SimpleNamespace(min_subcell_jacobian=subcell),
                           entry_displacement_mm=entry_mm)


def test_table1_says_why_a_figure_is_not_converged_from_its_two_runs():
    from stitchsim.studies.table1 import Table1Row

    def row(here, there, planned=(3.0, 3.5)):
        return Table1Row("4x10", 9.35, planned[0], 3.58, 0.02, unplanned=here, planned=here,
                         finer_mm={"unplanned": 9.90, "planned": planned[1],
                                   "countertraction": None},
                         finer_runs={"unplanned": there, "planned": there})

    grazing = row(_run(depth_mm=1.5), _run(depth_mm=1.1)).range_reason("unplanned")
    assert grazing == "a grazing exit (the track runs 1.10 mm under the surface)"
    folded = row(_run(), _run(subcell=-0.26)).range_reason("unplanned")
    assert folded == "the material folds inside cells (sub-cell det F -0.26)"
    entry = row(_run(entry_mm=3.0016), _run(entry_mm=2.9014)).range_reason("unplanned")
    assert "point constraint" in entry and entry.endswith("it moves 3.002 / 2.901 mm")
    wire = row(_run(entry_mm=3.0, hold_mm=0.33), _run(entry_mm=2.9, hold_mm=0.33))
    assert wire.range_reason("unplanned") == (
        "the entry, held over a 0.33 mm radius, finer than the needle zone's 0.625 mm "
        "particles, does not settle either: it moves 3.000 / 2.900 mm")
    settled = row(_run(entry_mm=3.0, hold_mm=0.33), _run(entry_mm=2.98, hold_mm=0.33))
    assert settled.range_reason("unplanned") == "it moves 0.550 mm under the halving"
    missed = row(_run(), _run()).range_reason("planned")
    assert missed.startswith("the plan misses 0.05 mm at both resolutions")
    # the entry is named only where nothing else explains the change (a dragged strip
    # moves its entry with it)
    dragged = row(_run(entry_mm=25.0), _run(entry_mm=25.9)).range_reason("planned")
    assert dragged.startswith("the plan misses") and "entry" not in dragged
    assert "misses" not in row(_run(), _run(), planned=(0.01, 0.2)).range_reason("planned")
    assert row(_run(), _run(), planned=(3.0, 3.01)).range_reason("planned") is None


class _Enough(Exception):
    pass


@pytest.mark.slow
def test_an_insertion_on_more_than_30000_particles_solves_its_first_steps():
    """The uniform 0.5 mm model of the 10x10 object (40 401 particles, 80 802 dofs): past
    the 46 340 dofs where int32 keys of the tangent's symmetric part overflowed."""
    from stitchsim.insertion import simulate
    from stitchsim.scenario import estimated_particle_count

    fine = load_scenario("scenarios/block_10x10.toml").with_values(
        **{"tissue.spacing_mm": 0.5, "tissue.needle_spacing_mm": 0.5})
    assert estimated_particle_count(fine) > 30_000
    steps = []

    def progress(done, total, message):
        steps.append(done)
        if done >= 3:
            raise _Enough

    with pytest.raises(_Enough):
        simulate(fine, progress=progress)
    assert steps[-1] == 3
