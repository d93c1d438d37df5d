"""stitchsim render: the MP4 decodes with the requested size, frame count and rate; a PNG
frame; bad arguments give one line, exit code 2 and no file."""

from __future__ import annotations

import os
import subprocess
import sys

import imageio.v2 as imageio_v2
import imageio.v3 as iio
import numpy as np
import pytest

from stitchsim.cli import main
from tests.render_support import ROOT, SCENARIO_3X10, stored_3x10, unplanned_3x10


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    return stored_3x10(str(tmp_path_factory.mktemp("stored")))


def _render(capsys, *argv):
    rc = main(["render", str(SCENARIO_3X10), *map(str, argv)])
    return rc, capsys.readouterr()


def test_mp4_has_size_frame_count_and_fps(tmp_path, stored, capsys):
    out = tmp_path / "stitch.mp4"
    rc, io = _render(capsys, "-o", out, "--from-result", stored, "--size", "320x240",
                     "--fps", "12", "--frames-per-step", "2", "--quiet")
    assert rc == 0, io.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stitch.mp4"]  # no temporary left
    n_steps = len(unplanned_3x10().steps)
    with imageio_v2.get_reader(out, format="FFMPEG") as reader:
        meta = reader.get_meta_data()
        frames = [frame for frame in reader]
    assert meta["fps"] == pytest.approx(12.0)
    assert meta["size"] == (320, 240)
    assert len(frames) == n_steps * 2
    assert frames[0].shape == (240, 320, 3)
    assert abs(frames[0].astype(int) - frames[-1]).mean() > 1.0


def test_png_frame_at_a_step(tmp_path, stored, capsys):
    out = tmp_path / "frame.png"
    rc, io = _render(capsys, "-o", out, "--from-result", stored, "--step", "0", "--size",
                     "320x240", "--camera", "overview")
    assert rc == 0, io.err
    assert "step 0 of" in io.out
    image = iio.imread(out)
    assert image.shape == (240, 320, 3)


@pytest.mark.parametrize("name, extra, message", [
    ("a.mp4", ["--size", "640by480"], "--size"),
    ("a.mp4", ["--size", "641x480"], "--size"),
    ("a.mp4", ["--camera", "ceiling"], "--camera"),
    ("a.avi", [], "output must end in"),
    ("a", [], "output must end in"),
    ("a.png", ["--step", "999"], "--step"),
    ("a.png", ["--step", "-1"], "--step"),
    ("a.mp4", ["--step", "3"], "--step"),
    ("a.mp4", ["--fps", "0"], "--fps"),
    ("a.mp4", ["--magnify", "0"], "--magnify"),
    ("a.mp4", ["--side-by-side"], "--side-by-side"),
])
def test_bad_arguments_leave_no_file(tmp_path, stored, capsys, name, extra, message):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    rc, io = _render(capsys, "-o", out_dir / name, "--from-result", stored, *extra)
    assert rc == 2
    lines = io.err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], io.err
    assert list(out_dir.iterdir()) == []


def test_missing_output_folder(tmp_path, stored, capsys):
    rc, io = _render(capsys, "-o", tmp_path / "missing" / "a.mp4", "--from-result", stored)
    assert rc == 2 and len(io.err.strip().splitlines()) == 1
    assert "does not exist" in io.err
    assert not (tmp_path / "missing").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into read-only folders")
def test_unwritable_output_folder(tmp_path, stored, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        rc, io = _render(capsys, "-o", folder / "a.mp4", "--from-result", stored)
    finally:
        folder.chmod(0o700)
    assert rc == 2 and "not writable" in io.err and list(folder.iterdir()) == []


def test_result_of_another_scenario_is_refused(tmp_path, stored, capsys):
    other = ROOT / "scenarios" / "block_10x10.toml"
    rc, io = main(["render", str(other), "-o", str(tmp_path / "a.mp4"), "--from-result",
                   str(stored)]), capsys.readouterr()
    assert rc == 2 and "not" in io.err and len(io.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_osmesa_renders_or_fails_in_one_line(tmp_path, stored):
    """--gl osmesa in a fresh process: a PNG where OSMesa is installed, else one line and
    exit code 2 (this machine has no libOSMesa)."""
    out = tmp_path / "osmesa.png"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.run([sys.executable, "-m", "stitchsim.cli", "render", str(SCENARIO_3X10),
                           "-o", str(out), "--from-result", str(stored), "--size", "128x96",
                           "--gl", "osmesa", "--quiet"], capture_output=True, text=True,
                          env=env, timeout=300)
    if proc.returncode == 0:
        assert iio.imread(out).shape == (96, 128, 3)
    else:
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and "osmesa" in proc.stderr
        assert list(tmp_path.iterdir()) == []


def test_side_by_side_video(tmp_path, stored, capsys, monkeypatch):
    """--side-by-side: unplanned (stored) left and a planner (here a stand-in that relabels
    the unplanned stitch with fewer steps) right; frames = max(N) x frames per step."""
    import dataclasses

    import stitchsim.planning.names
    import stitchsim.planning.runner
    from stitchsim.insertion import DisplacementField

    base = unplanned_3x10()
    short = len(base.steps) - 5
    planned = dataclasses.replace(base, plan="stand-in", steps=base.steps[:short],
                                  displacement_field=DisplacementField(
                                      base.displacement_field.particles,
                                      base.displacement_field.dilation,
                                      base.displacement_field.coefficients[:short + 1]),
                                  track_reference_mm=base.track_reference_mm[:short + 1])
    monkeypatch.setattr(stitchsim.planning.runner, "PLANS", ("none", "stand-in"))
    monkeypatch.setattr(stitchsim.planning.names, "PLANS", ("none", "stand-in"))
    monkeypatch.setattr(stitchsim.planning.runner, "run_plan", lambda scenario, plan, progress=None:
                        planned)
    out = tmp_path / "both.mp4"
    rc, io = _render(capsys, "-o", out, "--from-result", stored, "--plan", "stand-in",
                     "--side-by-side", "--size", "640x240", "--frames-per-step", "1",
                     "--quiet")
    assert rc == 0, io.err
    with imageio_v2.get_reader(out, format="FFMPEG") as reader:
        frames = [frame for frame in reader]
    assert len(frames) == len(base.steps) * 1
    assert frames[0].shape == (240, 640, 3)
    # the right panel holds its final state once its steps are done, while the left one
    # still moves (H.264 leaves a few grey levels of coding noise in a still panel)
    right = np.abs(frames[-1][:, 330:].astype(int) - frames[-2][:, 330:]).mean()
    left = np.abs(frames[-1][:, :310].astype(int) - frames[-2][:, :310]).mean()
    assert right < 0.5 * left, (right, left)
    assert np.abs(frames[-1][:, :310].astype(int) - frames[-2][:, :310]).mean() > 0.1
