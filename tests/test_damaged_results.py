"""A damaged stored result (truncated, another array under a name, metadata without its
keys, a plan-stitch JSON whose result_file names a JSON, a non-finite or huge number, a
field with too few steps or non-finite coefficients) is refused in one line naming the file,
exit 2, never rendered or checked."""

import json
from pathlib import Path

import numpy as np
import pytest

from stitchsim.cli import main
from stitchsim.errors import InputError
from stitchsim.results import STORED_NUMBER_MAX, load_result
from tests.render_support import stored_3x10, unplanned_3x10

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "scenarios/block_3x10.toml")


def _arrays(folder):
    with np.load(stored_3x10(str(folder))) as data:
        return {k: data[k] for k in data.files}


def _meta(arrays):
    return json.loads(bytes(arrays["meta"]).decode())


def _with(arrays, **changes):
    out = dict(arrays)
    for key, value in changes.items():
        if key == "meta" and not isinstance(value, np.ndarray):
            value = np.frombuffer(json.dumps(value).encode(), dtype=np.uint8)
        out[key] = value
    return out


def _damage(kind, arrays):
    meta = _meta(arrays)
    result = meta["result"]
    coefficients = arrays["coefficients"].copy()
    if kind == "other array under a name":
        return _with(arrays, particles=np.zeros(3))
    if kind == "meta not JSON":
        return _with(arrays, meta=np.zeros(3))
    if kind == "meta a list":
        return _with(arrays, meta=[1, 2])
    if kind in ("no scenario", "no result"):
        meta.pop(kind.split()[1])
        return _with(arrays, meta=meta)
    if kind == "scenario not a table":
        return _with(arrays, meta={**meta, "scenario": [1]})
    if kind == "no steps":
        result.pop("steps")
        return _with(arrays, meta=meta)
    if kind == "too few steps in the field":
        return _with(arrays, coefficients=coefficients[:2])
    if kind == "non-finite coefficient":
        coefficients[3, 7, 1] = np.nan
        return _with(arrays, coefficients=coefficients)
    if kind == "negative dilation":
        return _with(arrays, dilation=-arrays["dilation"])
    if kind == "infinite track":
        track = arrays["track_deformed_mm"].copy()
        track[0, 0] = np.inf
        return _with(arrays, track_deformed_mm=track)
    if kind == "NaN exit error":
        result["exit_error_mm"] = float("nan")
        return _with(arrays, meta=meta)
    if kind == "huge step angle":
        result["steps"][2]["theta_rad"] = 1e300
        return _with(arrays, meta=meta)
    raise AssertionError(kind)


DAMAGE = ["other array under a name", "meta not JSON", "meta a list", "no scenario",
          "no result", "scenario not a table", "no steps", "too few steps in the field",
          "non-finite coefficient", "negative dilation", "infinite track", "NaN exit error",
          "huge step angle"]


@pytest.mark.parametrize("kind", DAMAGE)
def test_a_damaged_stored_result_is_one_line_naming_the_file(tmp_path, capsys, kind):
    path = tmp_path / "damaged.npz"
    np.savez(path, **_damage(kind, _arrays(tmp_path)))
    with pytest.raises(InputError) as info:
        load_result(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    rc = main(["feasibility", SCENARIO, "--from-result", str(path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and str(path) in err[0], err


def test_a_truncated_stored_result(tmp_path, capsys):
    good = stored_3x10(str(tmp_path))
    path = tmp_path / "truncated.npz"
    path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(InputError, match="not a stitchsim result file") as info:
        load_result(path)  # as render --from-result reads it
    assert str(path) in str(info.value)
    rc = main(["feasibility", SCENARIO, "--from-result", str(path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and str(path) in err[0]


@pytest.mark.parametrize("names", [["self.json"], ["a.json", "b.json"], ["."]])
def test_a_plan_stitch_json_whose_result_file_is_no_stored_result(tmp_path, names):
    files = [tmp_path / n if n != "." else tmp_path / "dir.json" for n in names]
    for k, f in enumerate(files):  # each names the next (the last names the first)
        f.write_text(json.dumps({"result_file": names[(k + 1) % len(names)]}))
    with pytest.raises(InputError, match="result_file") as info:
        load_result(files[0])
    assert str(files[0]) in str(info.value)


def test_a_json_result_with_a_non_finite_or_huge_number(tmp_path, capsys):
    data = unplanned_3x10().to_dict()
    for value, name in ((float("nan"), "nan.json"), (10 * STORED_NUMBER_MAX, "huge.json")):
        damaged = json.loads(json.dumps(data))
        damaged["steps"][1]["centre_mm"][0] = value
        path = tmp_path / name
        path.write_text(json.dumps(damaged))
        rc = main(["feasibility", SCENARIO, "--from-result", str(path), "--quiet"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and str(path) in err[0], err
        assert "steps[1].centre_mm[0]" in err[0]


def test_the_undamaged_result_still_loads(tmp_path):
    result = load_result(stored_3x10(str(tmp_path)))
    assert result.displacement_field.n_steps == len(result.steps)
