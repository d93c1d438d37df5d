"""A Dask scheduler that does not answer, or dies mid-sweep: one line, never a hang, the
finished rows kept for --resume."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

import stitchsim.sweep.execute as execute
from stitchsim.cli import main
from tests.sweep_support import (
    SLEEP_ENV,
    SLEEPY_SPEC,
    cli_env,
    read_rows,
    sleepy_command,
    write_spec,
)

pytest.importorskip("distributed")


@pytest.fixture
def silent_port():
    """A TCP port that accepts connections and never says a word."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    accepted = []

    def accept():
        while True:
            try:
                accepted.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    server.close()
    for conn in accepted:
        conn.close()


def test_a_port_that_accepts_but_never_answers_is_one_line_not_a_hang(
        silent_port, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(execute, "DASK_CONNECT_TIMEOUT_S", 2)
    spec = write_spec(tmp_path, SLEEPY_SPEC)
    out = tmp_path / "rows.csv"
    start = time.monotonic()
    rc = main(["sweep", str(spec), "-o", str(out), "--dask", silent_port, "--quiet"])
    took = time.monotonic() - start
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert silent_port in err[0] and "no answer" in err[0] and "2 s" in err[0]
    assert took < 10 and not out.exists()


def _start(args: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *args], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=10)


def test_a_scheduler_that_dies_is_one_line_and_the_rows_are_kept(tmp_path):
    env = {**cli_env(), SLEEP_ENV: "60"}
    address_file = tmp_path / "scheduler.json"
    scheduler = _start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                        "--no-dashboard", "--scheduler-file", str(address_file)], env)
    worker = None
    sweep = None
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        worker = _start(["distributed.cli.dask_worker", address, "--nworkers", "1",
                         "--nthreads", "1", "--no-dashboard"], env)
        spec = write_spec(tmp_path, SLEEPY_SPEC)
        out = tmp_path / "rows.csv"
        sweep = subprocess.Popen(sleepy_command(str(spec), "-o", str(out), "--dask", address,
                                                "--quiet"),
                                 env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 start_new_session=True)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and sweep.poll() is None:
            if out.exists() and len(read_rows(out)) == 2:  # the two quick variants
                break
            time.sleep(0.1)
        assert sweep.poll() is None, sweep.communicate()
        _kill(scheduler)
        try:
            code = sweep.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("the sweep was still running 60 s after its scheduler died")
        _, err = sweep.communicate(timeout=10)
        lines = err.decode().strip().splitlines()
        assert code == 1 and len(lines) == 1, lines
        assert "--resume" in lines[0] and "2 variants not run" in lines[0]
        assert len(read_rows(out)) == 2
    finally:
        for proc in (sweep, worker, scheduler):
            if proc is not None:
                _kill(proc)
