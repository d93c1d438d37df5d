"""Sweep specs: expansion (product, zip, ranges, Latin hypercube), variant ids, bad specs."""

from __future__ import annotations

import time

import pytest

from stitchsim.cli import main
from stitchsim.errors import InputError
from stitchsim.scenario import load_scenario
from stitchsim.sweep.spec import load_sweep_spec, variant_id
from tests.sweep_support import CHEAP_BASE, ROOT, run_cli, write_spec

TWO_AXES = """
planners = ["none", "open-loop"]
[[axis]]
field = "tissue.height_mm"
values = [25.0, 30]
[[axis]]
field = "bite.centre_x_mm"
start = 20.0
stop = 25.0
count = 3
"""


def test_product_expands_in_axis_order_with_planners_innermost(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, TWO_AXES))
    assert spec.fields == ("tissue.height_mm", "bite.centre_x_mm")
    assert spec.axes[1].values == (20.0, 22.5, 25.0)
    got = [(tuple(v.axis_values.values()), v.planner) for v in spec.variants]
    assert got[:3] == [((25.0, 20.0), "none"), ((25.0, 20.0), "open-loop"),
                       ((25.0, 22.5), "none")]
    assert len(got) == 2 * 3 * 2 and len(set(got)) == len(got)
    # the TOML integer 30 is held as the scenario holds it (a float)
    assert got[-1] == ((30.0, 25.0), "open-loop")
    assert isinstance(spec.variants[-1].axis_values["tissue.height_mm"], float)
    assert spec.variants[0].scenario["tissue"]["height_mm"] == 25.0
    assert spec.variants[0].scenario["bite"]["centre_x_mm"] == 20.0


def test_zip_pairs_the_ith_values(tmp_path):
    body = (TWO_AXES.replace('planners = ["none", "open-loop"]', 'combine = "zip"')
            .replace("[25.0, 30]", "[25.0, 30.0, 35.0]"))
    spec = load_sweep_spec(write_spec(tmp_path, body))
    assert [tuple(v.axis_values.values()) for v in spec.variants] == [
        (25.0, 20.0), (30.0, 22.5), (35.0, 25.0)]


def test_variant_ids_are_stable_and_follow_the_physics(tmp_path):
    a = load_sweep_spec(write_spec(tmp_path, TWO_AXES))
    reworded = TWO_AXES.replace("[25.0, 30]", "[25, 30.0]").replace("[[axis]]",
                                                                    "# note\n[[axis]]", 1)
    b = load_sweep_spec(write_spec(tmp_path, reworded))
    assert [v.variant_id for v in a.variants] == [v.variant_id for v in b.variants]
    ids = [v.variant_id for v in a.variants]
    assert len(set(ids)) == len(ids) and all(len(i) == 16 for i in ids)
    v = a.variants[0]
    assert variant_id(v.scenario, v.planner) == v.variant_id
    assert variant_id(v.scenario, "iterative") != v.variant_id
    renamed = {**v.scenario, "name": "other", "description": "cosmetic"}
    assert variant_id(renamed, v.planner) == v.variant_id
    thicker = {**v.scenario, "tissue": {**v.scenario["tissue"], "thickness_mm": 9.0}}
    assert variant_id(thicker, v.planner) != v.variant_id


def _spec_with_arm(folder, arm: bytes):
    """TWO_AXES on a base whose [robot] names arm.xml beside it (written with ``arm``)."""
    folder.mkdir(parents=True)
    spec = write_spec(folder, TWO_AXES)
    (folder / "base.toml").write_text(CHEAP_BASE + '[robot]\narm_file = "arm.xml"\n')
    (folder / "arm.xml").write_bytes(arm)
    return load_sweep_spec(spec)


def test_variant_ids_follow_the_arm_file_content_not_its_path(tmp_path):
    arm = (ROOT / "models" / "panda.xml").read_bytes()
    a = _spec_with_arm(tmp_path / "checkout", arm)
    b = _spec_with_arm(tmp_path / "other" / "machine", arm)
    paths = {s.variants[0].scenario["robot"]["arm_file"] for s in (a, b)}
    assert len(paths) == 2  # the scenarios hold absolute paths
    assert [v.variant_id for v in a.variants] == [v.variant_id for v in b.variants]
    edited = _spec_with_arm(tmp_path / "edited", arm + b"<!-- a recalibrated arm -->\n")
    assert not {v.variant_id for v in edited.variants} & {v.variant_id for v in a.variants}


def test_latin_hypercube_axes_are_sampled_jointly_with_the_seed(tmp_path):
    body = """
samples = 5
seed = 3
[[axis]]
field = "tissue.lam_MPa"
uniform = [0.15, 0.25]
[[axis]]
field = "bite.centre_x_mm"
values = [20.0, 25.0]
[[axis]]
field = "tissue.mu_MPa"
uniform = [0.1, 0.2]
"""
    spec = load_sweep_spec(write_spec(tmp_path, body))
    again = load_sweep_spec(write_spec(tmp_path, body))
    other = load_sweep_spec(write_spec(tmp_path, body.replace("seed = 3", "seed = 4")))
    lam, mu = spec.axes[0].values, spec.axes[2].values
    assert lam == again.axes[0].values and lam != other.axes[0].values
    assert all(0.15 <= x <= 0.25 for x in lam) and all(0.1 <= x <= 0.2 for x in mu)
    # Latin hypercube: exactly one sample in each fifth of each range
    assert sorted(int((x - 0.15) / 0.1 * 5) for x in lam) == [0, 1, 2, 3, 4]
    assert sorted(int((x - 0.1) / 0.1 * 5) for x in mu) == [0, 1, 2, 3, 4]
    # product: the 5 (lam, mu) points x 2 bites, not 5 x 2 x 5
    assert len(spec.variants) == 10
    pairs = {(v.axis_values["tissue.lam_MPa"], v.axis_values["tissue.mu_MPa"])
             for v in spec.variants}
    assert pairs == set(zip(lam, mu, strict=True))


def test_robot_fields_can_be_swept(tmp_path):
    spec = load_sweep_spec(write_spec(tmp_path, '[[axis]]\nfield = "robot.base_yaw_deg"\n'
                                                "values = [40.0, 52.0]\n"))
    assert [v.scenario["robot"]["base_yaw_deg"] for v in spec.variants] == [40.0, 52.0]


def test_sample_sweep_is_the_24_run_table1_grid():
    spec = load_sweep_spec(ROOT / "scenarios" / "sample_sweep.toml")
    assert len(spec.variants) == 24 and spec.feasibility
    assert spec.planners == ("none", "open-loop")
    assert spec.axes[0].values == (100.0, 50.0, 40.0, 30.0)
    # the height axis on block_10x10 gives exactly the physics of the four paper files
    sections = ("tissue", "needle", "bite", "solver")
    for name, height in (("10x10", 100.0), ("5x10", 50.0), ("4x10", 40.0), ("3x10", 30.0)):
        paper = load_scenario(ROOT / "scenarios" / f"block_{name}.toml").to_dict()
        mine = next(v for v in spec.variants if v.axis_values == {
            "tissue.height_mm": height, "bite.centre_x_mm": 25.0})
        assert {k: paper[k] for k in sections} == {k: mine.scenario[k] for k in sections}


AXIS = '[[axis]]\nfield = "tissue.height_mm"\nvalues = [25.0, 30.0]\n'
OTHER_AXIS = '[[axis]]\nfield = "bite.centre_x_mm"\nvalues = [20.0]\n'


@pytest.mark.parametrize("body, field, what", [
    ("colour = 'red'\n" + AXIS, "colour", "unknown field"),
    (AXIS.replace("[25.0, 30.0]", "[]"), "axis.tissue.height_mm.values", "empty"),
    ('combine = "zip"\n' + AXIS + OTHER_AXIS, "axis.bite.centre_x_mm", "equal length"),
    ('planners = ["none", "fast"]\n' + AXIS, "planners", "unknown planner 'fast'"),
    (AXIS.replace("height_mm", "heigth_mm"), "axis[1].field", "unknown scenario field"),
    (AXIS.replace("tissue.", "tisue."), "axis[1].field", "unknown scenario section"),
    (AXIS.replace("30.0]", "5.0]"), "axis.tissue.height_mm.values", "rejected by the scenario"),
    (AXIS.replace("30.0]", "-1.0]"), "axis.tissue.height_mm.values", "must be >= 0.001"),
    (AXIS.replace("30.0]", "25]"), "axis.tissue.height_mm.values", "appears twice"),
    (AXIS + "step = 1.0\n", "axis.tissue.height_mm.step", "unknown field"),
    (AXIS.replace("values = [25.0, 30.0]", "uniform = [20.0, 30.0]"), "samples", "missing"),
    (AXIS.replace("values = [25.0, 30.0]", "start = 20.0\nstop = 30.0\ncount = 1"),
     "axis.tissue.height_mm.count", ">= 2"),
    ("", "axis", "missing"),
    ("feasibility = 1\n" + AXIS, "feasibility", "true or false"),
    ('[[axis]]\nfield = "bite.centre_x_mm"\nvalues = [30.0]\n'
     '[[axis]]\nfield = "tissue.width_mm"\nvalues = [38.0]\n', "axis", "combination"),
])
def test_bad_spec_gives_one_line_naming_file_and_field(tmp_path, capsys, body, field, what):
    path = write_spec(tmp_path, body)
    with pytest.raises(InputError) as info:
        load_sweep_spec(path)
    assert str(info.value).startswith(f"{path}: {field}: "), str(info.value)
    assert what in str(info.value)
    assert main(["sweep", str(path), "-o", str(tmp_path / "out.csv")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"stitchsim: error: {info.value}"]
    assert not (tmp_path / "out.csv").exists()


def test_missing_base_names_the_spec_field(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('base = "missing.toml"\n' + AXIS)
    with pytest.raises(InputError, match=r"s\.toml: base: file not found"):
        load_sweep_spec(path)


def test_cli_bad_spec_exit_2_without_traceback(tmp_path):
    path = write_spec(tmp_path, AXIS.replace("[25.0, 30.0]", "[]"))
    out = run_cli(str(path), "-o", str(tmp_path / "out.csv"))
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{path}: axis.tissue.height_mm.values: empty" in lines[0]
    assert "Traceback" not in out.stderr


def test_needle_preset_can_be_swept(tmp_path):
    """A preset axis brings each preset's radius, arc and wire diameter (the base scenario's
    SH geometry does not stay); an unknown preset is refused naming the axis."""
    from stitchsim.needles import NEEDLE_PRESETS

    spec = load_sweep_spec(write_spec(tmp_path, '[[axis]]\nfield = "needle.preset"\n'
                                                'values = ["SH", "CT-1"]\n'))
    needles = [v.scenario["needle"] for v in spec.variants]
    assert [n["preset"] for n in needles] == ["SH", "CT-1"]
    for needle in needles:
        preset = NEEDLE_PRESETS[needle["preset"]]
        assert (needle["radius_mm"], needle["arc_rad"], needle["wire_diameter_mm"]) == (
            preset.radius_mm, preset.arc_rad, preset.wire_diameter_mm)
    assert spec.variants[0].variant_id != spec.variants[1].variant_id
    # with the radius swept beside it, the axis value wins
    spec = load_sweep_spec(write_spec(tmp_path, '[[axis]]\nfield = "needle.preset"\n'
                                                'values = ["CT-1"]\n[[axis]]\n'
                                                'field = "needle.radius_mm"\nvalues = [9.5]\n'))
    assert spec.variants[0].scenario["needle"]["radius_mm"] == 9.5
    path = write_spec(tmp_path, '[[axis]]\nfield = "needle.preset"\nvalues = ["XL"]\n')
    with pytest.raises(InputError, match=r"axis\.needle\.preset\.values: 'XL' is rejected.*"
                                         r"must be one of SH, CT-1"):
        load_sweep_spec(path)


@pytest.mark.parametrize("body, field", [
    (AXIS.replace("values = [25.0, 30.0]", "start = 20.0\nstop = 30.0\ncount = 1000000000000"),
     "axis.tissue.height_mm.count"),
    ("samples = 1000000000000\n" + AXIS.replace("values = [25.0, 30.0]",
                                                 "uniform = [20.0, 30.0]"), "samples"),
    ('planners = ["none", "open-loop"]\n'
     + "".join(f'[[axis]]\nfield = "{name}"\nstart = 0.1\nstop = 0.2\ncount = 100\n'
               for name in ("tissue.lam_MPa", "tissue.mu_MPa", "tissue.thickness_mm")),
     "axis"),
])
def test_too_many_variants_are_refused_before_any_is_built(tmp_path, body, field):
    path = write_spec(tmp_path, body)
    started = time.perf_counter()
    with pytest.raises(InputError) as info:
        load_sweep_spec(path)
    assert time.perf_counter() - started < 30
    message = str(info.value)
    assert message.startswith(f"{path}: {field}: ") and "limit of 100,000" in message
