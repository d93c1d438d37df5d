"""The library scripts under examples/ run as a user would run them and print what their
docstrings say."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("script, says", [
    ("run_scenario.py", "block_10x10: unplanned 1.8910 mm, planned 0.0040 mm"),
    pytest.param("plan_on_perturbed_tissue.py",
                 "executed on the stiffer one: exit error 0.240 mm",
                 marks=pytest.mark.slow),  # 16 s: the two others keep the default run short
    pytest.param("feasibility_check.py", "verdict feasible", marks=pytest.mark.slow),  # 8 s
])
def test_an_example_runs_and_prints_its_result(script, says):
    done = subprocess.run([sys.executable, str(ROOT / "examples" / script)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert says in done.stdout, done.stdout
