"""The stored centre-only verdict is read only for the scenario it was computed on: same
content hash, resolution (spacing, needle-zone spacing, step) and model revision."""

import dataclasses
import json

import pytest

import stitchsim.studies.verdict as vd
from stitchsim.errors import InputError
from stitchsim.studies.table1 import paper_scenarios


def stored(path, scenarios):
    """A verdict file with one verdict per scenario, keyed to it."""
    rows = [vd.CentreVerdict(name, 0.4, 0.3, "centre only, optimised", 9, "budget", {},
                             False, 0.05, key=vd.verdict_key(s)).to_dict()
            for name, s in scenarios.items()]
    path.write_text(json.dumps({"objects": rows}))
    return path


def test_a_verdict_is_read_for_its_own_scenario_only(tmp_path):
    paper = paper_scenarios("scenarios")
    path = stored(tmp_path / "v.json", paper)
    found, refused = vd.read_verdicts(path, paper)
    assert set(found) == set(paper) and refused == []
    # the foundation objects have the paper objects' names, not their physics
    found, refused = vd.read_verdicts(path, paper_scenarios("scenarios/foundation"))
    assert found == {} and len(refused) == 4
    assert all("scenario_sha256" in line and str(path) in line for line in refused)


@pytest.mark.parametrize("field, value, named", [
    ("tissue.spacing_mm", 1.25, "spacing_mm"),
    ("tissue.needle_spacing_mm", 0.3125, "needle_spacing_mm"),
    ("needle.step_rad", 0.1, "step_rad"),
    ("tissue.thickness_mm", 4.0, "scenario_sha256"),
])
def test_another_resolution_or_scenario_is_refused_and_named(tmp_path, field, value, named):
    paper = {"10x10": paper_scenarios("scenarios")["10x10"]}
    path = stored(tmp_path / "v.json", paper)
    changed = {"10x10": paper["10x10"].with_values(**{field: value})}
    found, refused = vd.read_verdicts(path, changed)
    assert found == {} and len(refused) == 1 and named in refused[0]


def test_another_model_revision_is_refused(tmp_path, monkeypatch):
    paper = {"10x10": paper_scenarios("scenarios")["10x10"]}
    path = stored(tmp_path / "v.json", paper)
    monkeypatch.setattr(vd, "MODEL_REVISION", vd.MODEL_REVISION + 1)
    found, refused = vd.read_verdicts(path, paper)
    assert found == {} and "code_version" in refused[0]


def test_a_verdict_without_a_key_is_refused_and_a_damaged_file_named(tmp_path):
    paper = {"10x10": paper_scenarios("scenarios")["10x10"]}
    row = dataclasses.replace(vd.CentreVerdict("10x10", 0.0, 0.0, "aim", 1, "met", {}, True,
                                               0.05)).to_dict()
    del row["key"]
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"objects": [row]}))
    found, refused = vd.read_verdicts(path, paper)
    assert found == {} and "without the key" in refused[0]
    path.write_text('{"objects": [1, 2]}')
    with pytest.raises(InputError, match="old.json: damaged verdict file"):
        vd.read_verdicts(path, paper)


@pytest.mark.parametrize("field,value", [("best_mm", "0.3"), ("best_mm", float("nan")),
                                         ("sensitivity", [1.0]), ("insertions", 2.5),
                                         ("reachable", "yes"), ("tol_mm", -1.0),
                                         ("key", "abc")])
def test_a_verdict_of_the_wrong_type_is_refused_when_read(tmp_path, field, value):
    """(it used to pass the reader and break Table 1's printing after all its insertions)"""
    paper = paper_scenarios("scenarios")
    path = stored(tmp_path / "v.json", paper)
    data = json.loads(path.read_text())
    data["objects"][2][field] = value
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match=f"v.json: damaged verdict file .*{field}"):
        vd.read_verdicts(path, paper)


def test_table1_reads_a_bad_verdicts_file_before_any_insertion(tmp_path, monkeypatch,
                                                              capsys):
    import stitchsim.studies.table1 as table1_module
    from stitchsim.cli import main

    def refuse(*args, **kwargs):
        raise AssertionError("Table 1 started before its --verdicts file was read")

    monkeypatch.setattr(table1_module, "table1", refuse)
    path = stored(tmp_path / "v.json", paper_scenarios("scenarios"))
    data = json.loads(path.read_text())
    data["objects"][0]["sensitivity"] = "none"
    path.write_text(json.dumps(data))
    rc = main(["table1", "--verdicts", str(path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and str(path) in err[0]


@pytest.mark.parametrize("objects", [
    ("10x10", "5x10"),  # the aim rule meets it: one insertion each
    pytest.param(("4x10", "3x10"), marks=pytest.mark.slow),  # the optimiser's 24 insertions
])
def test_the_stored_verdict_file_is_what_centre_verdict_computes_today(objects):
    """docs/centre_only_verdict.json is regenerated here and must agree: a stale reference
    (an older model's numbers, or no key) fails this test, not only Table 1's reader."""
    paper = paper_scenarios("scenarios")
    found, refused = vd.read_verdicts(vd.VERDICT_FILE, paper)
    assert refused == [] and set(found) == set(paper)
    fresh = vd.centre_verdicts({name: paper[name] for name in objects}, workers=1)
    for verdict in fresh:
        stored = found[verdict.object]
        assert verdict.key == stored.key
        assert verdict.best_mm == pytest.approx(stored.best_mm, rel=1e-9, abs=1e-12)
        assert (verdict.strategy, verdict.reachable, verdict.insertions) == (
            stored.strategy, stored.reachable, stored.insertions)


def test_the_verdict_says_whether_the_search_ended_or_ran_out_and_what_the_plan_costs():
    load = {"peak_displacement_mm": 40.46, "max_principal_stretch": 3.3,
            "peak_needle_force_N": 11.05}
    sens = {"centre_x_at_0.33": 0.19}
    out = vd.CentreVerdict("4x10", 1.45, 0.13, "centre only, optimised", 25,
                           "the budget of 24 insertions is used", sens, False, 0.05,
                           tissue_load=load)
    assert out.text() == ("not reached by centre motion in 25 insertions: best 0.13 mm "
                          "(|d exit / d centre| <= 0.19, peak displacement 40 mm, needle "
                          "force 11.1 N)")
    ended = dataclasses.replace(out, stopped="no step longer than 0.05 mm reduces it")
    assert ended.text().startswith("not reachable by centre motion: best 0.13 mm")
    met = dataclasses.replace(out, best_mm=0.0365, reachable=True)
    assert met.text() == ("reachable by centre motion (centre only, optimised: 0.036 mm, "
                          "peak displacement 40 mm, needle force 11.1 N)")
    assert vd.CentreVerdict.from_dict(json.loads(json.dumps(met.to_dict()))) == met
    with pytest.raises(ValueError, match="tissue_load"):
        vd.CentreVerdict.from_dict({**met.to_dict(), "tissue_load": {"peak": 1.0}})
