"""SIGTERM is Ctrl-C for every command: plan-stitch and render stop with one line (exit
130), leave no partial file and no child process (render's ffmpeg included)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from tests.render_support import SCENARIO_3X10, stored_3x10

ROOT = Path(__file__).resolve().parents[1]
#: The longest a stopped command may take to exit, s.
STOP_S = 20.0


def _start(*argv: str, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "stitchsim.cli", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)


def _terminate(proc: subprocess.Popen, children: set[int]) -> tuple[int, str]:
    proc.send_signal(signal.SIGTERM)  # the command only, not its process group
    try:
        code = proc.wait(timeout=STOP_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"still running {STOP_S} s after SIGTERM")
    _, err = proc.communicate(timeout=10)
    deadline = time.monotonic() + 5
    while _alive(children) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _alive(children)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"children {sorted(left)} outlived their terminated command"
    return code, err.decode()


def _alive(pids: set[int]) -> set[int]:
    out = set()
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                out.add(pid)
        except psutil.NoSuchProcess:
            pass
    return out


def _wait_for(condition, proc: subprocess.Popen, what: str, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"the command ended (rc {proc.returncode}) before {what}: "
                        f"{proc.communicate()[1].decode()[-500:]}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"no {what} within {timeout_s} s")
        time.sleep(0.05)


def _children(proc: subprocess.Popen) -> set[int]:
    try:
        return {c.pid for c in psutil.Process(proc.pid).children(recursive=True)}
    except psutil.NoSuchProcess:
        return set()


def test_sigterm_stops_render_without_part_file_or_ffmpeg(tmp_path):
    stored = stored_3x10(str(tmp_path))
    out = tmp_path / "video"
    out.mkdir()
    proc = _start("render", str(SCENARIO_3X10), "-o", str(out / "v.mp4"), "--from-result",
                  str(stored), "--size", "320x240", "--frames-per-step", "100", "--quiet",
                  cwd=tmp_path)
    seen: set[int] = set()

    def encoding() -> bool:
        seen.update(_children(proc))
        return any(psutil.Process(p).name().startswith("ffmpeg") for p in _alive(seen))

    _wait_for(encoding, proc, "ffmpeg child")
    time.sleep(0.5)
    assert list(out.iterdir()), "no temporary video yet"
    code, err = _terminate(proc, seen | _children(proc))
    assert code == 130 and err.strip().splitlines() == ["stitchsim: interrupted"], err
    assert list(out.iterdir()) == []


@pytest.mark.slow  # 8 s
def test_sigterm_stops_plan_stitch_with_one_line_and_no_file(tmp_path):
    out = tmp_path / "plan"
    out.mkdir()
    proc = _start("plan-stitch", str(SCENARIO_3X10),
                  "--json", str(out / "plan.json"), "--quiet", cwd=tmp_path)
    time.sleep(8.0)  # past the imports, into its 24 insertions (about a minute)
    assert proc.poll() is None, proc.communicate()[1].decode()
    code, err = _terminate(proc, _children(proc))
    assert code == 130 and err.strip().splitlines() == ["stitchsim: interrupted"], err
    assert list(out.iterdir()) == []
