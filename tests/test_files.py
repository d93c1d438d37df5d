"""Atomic whole-file writes: the mode of a normal new file, nothing left on an error."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from stitchsim.files import atomic_path, atomic_write_bytes, atomic_write_text


@pytest.fixture(params=[0o022, 0o077, 0o002])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_written_files_get_the_mode_of_a_new_file(tmp_path, umask):
    a = atomic_write_bytes(tmp_path / "a.bin", b"\x00\x01")
    b = atomic_write_text(tmp_path / "b.json", "{}\n")
    with atomic_path(tmp_path / "c.mp4") as temporary:
        assert temporary.parent == tmp_path and temporary.name.endswith(".part.mp4")
        temporary.write_bytes(b"video")
    assert a.read_bytes() == b"\x00\x01" and b.read_text() == "{}\n"
    for name in ("a.bin", "b.json", "c.mp4"):
        assert mode(tmp_path / name) == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "b.json", "c.mp4"]


def test_an_error_inside_leaves_no_file_and_no_temporary(tmp_path):
    with pytest.raises(RuntimeError, match="half way"):
        with atomic_path(tmp_path / "out.json") as temporary:
            temporary.write_text("{\"half\":")
            raise RuntimeError("half way")
    assert list(tmp_path.iterdir()) == []
    # an existing file is kept as it was
    (tmp_path / "out.json").write_text("old\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "out.json") as temporary:
            temporary.write_text("new")
            raise KeyboardInterrupt
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]
    assert (tmp_path / "out.json").read_text() == "old\n"


def test_results_and_trajectory_writers_share_it(tmp_path, umask):
    """The trajectory writer used to leave mkstemp's 0600."""
    from stitchsim.results import write_json
    from stitchsim.robot.trajectory import JointTrajectory

    write_json(tmp_path / "r.json", {"exit_error_mm": 0.5})
    m = 2
    trajectory = JointTrajectory(
        joint_names=("j1",), step_time_s=0.1, step=np.arange(m, dtype=float),
        time_s=np.arange(m) * 0.1, theta_rad=np.zeros(m), centre_mm=np.zeros((m, 2)),
        q=np.zeros((m, 1)), needle_centre_world_m=np.zeros((m, 3)),
        needle_quat_world=np.tile([1.0, 0.0, 0.0, 0.0], (m, 1)),
        ik_iterations=np.ones(m, dtype=np.int64), position_error_m=np.zeros(m),
        orientation_error_rad=np.zeros(m), converged=np.ones(m, dtype=bool))
    trajectory.write_csv(tmp_path / "q.csv")
    trajectory.write_json(tmp_path / "q.json")
    for name in ("r.json", "q.csv", "q.json"):
        assert mode(tmp_path / name) == 0o666 & ~umask, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["q.csv", "q.json", "r.json"]
