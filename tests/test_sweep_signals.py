"""A sweep's workers: they die with a killed parent, stop at once on SIGTERM, cap their threads.

The variants are artificial (``sweep_support.sleepy_variant``): two quick ones, then two that
sleep a minute, run by ``stitchsim sweep --workers 2`` in its own process group.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

import stitchsim.sweep.execute as execute
from stitchsim.cli import main
from stitchsim.pool import available_cores
from stitchsim.sweep.spec import load_sweep_spec
from tests.sweep_support import (
    MARKS_ENV,
    SLEEP_ENV,
    SLEEPY_SPEC,
    THREAD_VARIABLES,
    cli_env,
    read_rows,
    sleepy_command,
    sleepy_variant,
    write_spec,
)

psutil = pytest.importorskip("psutil")

#: How soon the workers must be gone, and a SIGTERMed sweep must have exited (s).
STOP_S = 5.0


@dataclass
class Running:
    proc: subprocess.Popen
    spec: Path
    out: Path
    quick: list[str]
    long: list[str]
    workers: set[int]


def _start(tmp_path: Path) -> Running:
    """Start the sleepy sweep; return once both long variants are running on workers."""
    spec = write_spec(tmp_path, SLEEPY_SPEC)
    variants = load_sweep_spec(spec).variants
    quick = [v.variant_id for v in variants if v.axis_values["bite.centre_x_mm"] < 22]
    long = [v.variant_id for v in variants if v.axis_values["bite.centre_x_mm"] > 22]
    marks = tmp_path / "marks"
    marks.mkdir()
    out = tmp_path / "r.csv"
    env = {**cli_env(), SLEEP_ENV: "60", MARKS_ENV: str(marks)}
    proc = subprocess.Popen(sleepy_command(str(spec), "-o", str(out), "--workers", "2",
                                           "--quiet"),
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    run = Running(proc, spec, out, quick, long, set())
    try:
        deadline = time.monotonic() + 60
        while not all((marks / f"{i}.json").exists() for i in long):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the long variants did not start"
            time.sleep(0.05)
        # and the parent has written the quick variants' rows (on a loaded machine it can
        # lag behind its workers)
        while not (out.exists() and sorted(r["variant_id"] for r in read_rows(out))
                   == sorted(quick)):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the quick variants' rows were not written"
            time.sleep(0.05)
        run.workers = {json.loads((marks / f"{i}.json").read_text())["pid"] for i in long}
        run.workers |= {p.pid for p in psutil.Process(proc.pid).children(recursive=True)}
    except BaseException:
        _cleanup(run)
        raise
    assert proc.pid not in run.workers and len(run.workers) == 2
    return run


def _alive(pids: set[int]) -> set[int]:
    out = set()
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                out.add(pid)
        except psutil.NoSuchProcess:
            pass
    return out


def _wait_gone(pids: set[int], timeout: float) -> set[int]:
    """The processes of ``pids`` still alive after up to ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while (left := _alive(pids)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def _cleanup(run: Running) -> None:
    """Kill whatever of this test's sweep is left (its process group and its workers)."""
    try:
        os.killpg(run.proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    for pid in _alive(run.workers):
        os.kill(pid, signal.SIGKILL)
    run.proc.communicate(timeout=10)


def _resume(run: Running, monkeypatch, capsys) -> str:
    """Resume the sweep in this process with quick artificial variants; its stdout."""
    monkeypatch.setattr(execute, "run_variant", sleepy_variant)
    monkeypatch.setenv(SLEEP_ENV, "0")
    monkeypatch.delenv(MARKS_ENV, raising=False)
    capsys.readouterr()
    assert main(["sweep", str(run.spec), "-o", str(run.out), "--resume", "--workers", "2",
                 "--quiet"]) == 0
    return capsys.readouterr().out


def test_killed_sweep_takes_its_workers_along_and_resume_works(tmp_path, monkeypatch, capsys):
    run = _start(tmp_path)
    try:
        os.kill(run.proc.pid, signal.SIGKILL)  # the parent only, not its process group
        run.proc.wait(timeout=10)
        left = _wait_gone(run.workers, STOP_S)
        assert not left, f"workers {sorted(left)} outlived their killed sweep"
    finally:
        _cleanup(run)
    # the results file is not locked by an orphan: resume runs the two abandoned variants
    printed = _resume(run, monkeypatch, capsys)
    assert "2 variants already in" in printed and "ran 2 on 2 workers" in printed
    ids = [r["variant_id"] for r in read_rows(run.out)]
    assert sorted(ids) == sorted(run.quick + run.long)


def test_sigterm_stops_the_sweep_at_once_and_resume_reruns_the_abandoned(tmp_path,
                                                                         monkeypatch, capsys):
    run = _start(tmp_path)
    try:
        start = time.monotonic()
        run.proc.send_signal(signal.SIGTERM)
        try:
            code = run.proc.wait(timeout=STOP_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the sweep was still running {STOP_S} s after SIGTERM")
        stopped_s = time.monotonic() - start
        print(f"stopped {stopped_s:.2f} s after SIGTERM")
        _, err = run.proc.communicate(timeout=10)
        assert code == 130 and err.decode().strip() == "stitchsim: interrupted"
        left = _wait_gone(run.workers, 1.0)
        assert not left, f"workers {sorted(left)} outlived their stopped sweep"
    finally:
        _cleanup(run)
    # the running variants wrote no row; resume runs exactly them
    assert sorted(r["variant_id"] for r in read_rows(run.out)) == sorted(run.quick)
    printed = _resume(run, monkeypatch, capsys)
    assert "2 variants already in" in printed and "ran 2 on 2 workers" in printed
    ids = [r["variant_id"] for r in read_rows(run.out)]
    assert sorted(ids[:2]) == sorted(run.quick) and sorted(ids[2:]) == sorted(run.long)


def test_each_worker_caps_its_threads(tmp_path, monkeypatch):
    spec = write_spec(tmp_path, SLEEPY_SPEC)
    marks = tmp_path / "marks"
    marks.mkdir()
    monkeypatch.setattr(execute, "run_variant", sleepy_variant)
    monkeypatch.setenv(SLEEP_ENV, "0")
    monkeypatch.setenv(MARKS_ENV, str(marks))
    assert main(["sweep", str(spec), "-o", str(tmp_path / "r.csv"), "--workers", "2",
                 "--quiet"]) == 0
    cap = max(1, available_cores() // 2)
    reports = [json.loads(p.read_text()) for p in marks.glob("*.json")]
    assert len(reports) == 4 and os.getpid() not in {r["pid"] for r in reports}
    for report in reports:
        blas = [t for t in report["threadpools"] if t["user_api"] == "blas"]
        assert blas, report["threadpools"]  # numpy's OpenBLAS at least (and MKL)
        for pool in report["threadpools"]:
            assert pool["num_threads"] <= cap, pool
        assert report["env"] == dict.fromkeys(THREAD_VARIABLES, str(cap))
