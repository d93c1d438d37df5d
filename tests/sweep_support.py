"""Shared inputs of the sweep tests: a cheap base scenario (about 1 s a run) and spec writers."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: A coarse 50 x 25 mm block: about 0.6 s unplanned, 1.5 s open-loop on one core.
CHEAP_BASE = """
name = "cheap"
[tissue]
width_mm = 50.0
height_mm = 25.0
thickness_mm = 10.0
needle_spacing_mm = 1.25
[needle]
step_rad = 0.16
"""

#: Timing columns, the only ones allowed to differ between runs of the same spec.
TIMING_COLUMNS = ("wall_time_s", "task_time_s")


def write_spec(folder: Path, body: str, name: str = "sweep.toml") -> Path:
    """Write the cheap base scenario and a spec ``base = "base.toml"`` + ``body``."""
    (folder / "base.toml").write_text(CHEAP_BASE)
    path = folder / name
    path.write_text('base = "base.toml"\n' + body)
    return path


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def without_timing(rows: list[dict[str, str]]) -> dict[str, dict[str, str]]:
    """variant_id -> row without the timing columns."""
    return {r["variant_id"]: {k: v for k, v in r.items() if k not in TIMING_COLUMNS}
            for r in rows}


def cli_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "stitchsim.cli", "sweep", *args]


def cli_env() -> dict[str, str]:
    """The environment of a CLI subprocess: this checkout's stitchsim first."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(cli_command(*args), capture_output=True, text=True, env=cli_env(),
                          timeout=timeout)


# ------------------------------------------------------------ artificial variants
#: Seconds a long artificial variant sleeps (``sleepy_variant``).
SLEEP_ENV = "STITCHSIM_TEST_SLEEP_S"
#: A folder where each artificial variant writes ``<variant_id>.json`` when it starts.
MARKS_ENV = "STITCHSIM_TEST_MARKS"
#: The thread-count variables a worker reports.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")

#: Four variants of the cheap base: with ``sleepy_variant`` the first two (bite centre
#: x < 22 mm) are quick, the last two sleep ``$STITCHSIM_TEST_SLEEP_S``.
SLEEPY_SPEC = '[[axis]]\nfield = "bite.centre_x_mm"\nvalues = [19.0, 21.0, 23.0, 25.0]\n'


def sleepy_variant(task: dict) -> dict:
    """Stands in for ``run_variant`` without physics: 0.05 s for a bite centre below 22 mm,
    ``$STITCHSIM_TEST_SLEEP_S`` (default 0) otherwise; first writes ``$STITCHSIM_TEST_MARKS/
    <variant_id>.json`` (pid, ``threadpool_info()``, thread variables) if that is set."""
    import json
    import time

    from threadpoolctl import threadpool_info

    marks = os.environ.get(MARKS_ENV)
    if marks:
        info = {"pid": os.getpid(), "threadpools": threadpool_info(),
                "env": {k: os.environ.get(k) for k in THREAD_VARIABLES}}
        tmp = Path(marks) / f"{task['variant_id']}.tmp"
        tmp.write_text(json.dumps(info))
        tmp.rename(tmp.with_suffix(".json"))
    centre = task["scenario"]["bite"]["centre_x_mm"]
    time.sleep(float(os.environ.get(SLEEP_ENV, "0")) if centre > 22 else 0.05)
    return {"variant_id": task["variant_id"], "status": "ok", "exit_error_mm": centre / 100,
            "n_steps": 1, "wall_time_s": 0.0, "task_time_s": 0.0, "error": ""}


def sleepy_sweep(argv: list[str]) -> int:
    """``stitchsim sweep ARGV`` with ``sleepy_variant`` as the worker function."""
    import stitchsim.sweep.execute as execute
    from stitchsim.cli import main

    execute.run_variant = sleepy_variant
    return main(["sweep", *argv])


def sleepy_command(*args: str) -> list[str]:
    """The command line of ``sleepy_sweep(args)`` in a new Python process."""
    code = ("import sys; from tests.sweep_support import sleepy_sweep; "
            "sys.exit(sleepy_sweep(sys.argv[1:]))")
    return [sys.executable, "-c", code, *args]
