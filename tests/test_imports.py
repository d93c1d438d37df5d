"""What imports what. Start-up: the command line answers --help and refuses bad options
without importing the heavy modules (MuJoCo, mink, SciPy's statistics and sparse solvers,
Dask, matplotlib, the MKL solver); each is imported where it is used. Layering: the
scenario does not import the insertion."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: never imported by the CLI before a command starts its work
HEAVY = ("mujoco", "mink", "scipy.stats", "scipy.sparse.linalg", "dask", "matplotlib",
         "pypardiso", "imageio")
#: not needed to print help either
FOR_WORK = ("numpy", "scipy", "stitchsim.rkpm", "stitchsim.insertion")


def modules_after(argv: list[str]) -> tuple[int, set[str]]:
    """Exit code of ``stitchsim.cli.main(argv)`` in a fresh interpreter, and which of HEAVY
    and FOR_WORK it had imported by then."""
    code = textwrap.dedent(f"""
        import json, sys
        import stitchsim.cli
        try:
            rc = stitchsim.cli.main({argv!r})
        except SystemExit as exc:
            rc = exc.code
        names = {list(HEAVY + FOR_WORK)!r}
        print(json.dumps([rc, [n for n in names if n in sys.modules]]))
    """)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True)
    rc, names = json.loads(out.stdout.strip().splitlines()[-1])
    return rc, set(names)


@pytest.mark.parametrize("argv", [["--help"], [], ["run", "--help"], ["feasibility", "--help"],
                                  ["plan-stitch", "--help"]])
def test_help_imports_no_model_and_no_heavy_module(argv):
    rc, imported = modules_after(argv)
    assert rc == 0
    assert imported == set(), imported


def test_render_help_imports_no_heavy_module():
    rc, imported = modules_after(["render", "--help"])  # its defaults' checks need numpy
    assert rc == 0
    assert imported.isdisjoint(HEAVY + ("stitchsim.rkpm",)), imported


@pytest.mark.parametrize("argv", [
    ["run", "scenarios/block_10x10.toml", "--noise-mm", "-1"],
    ["run", "scenarios/block_10x10.toml", "--plan", "fast"],
    ["feasibility", "scenarios/block_10x10.toml", "--noise-mm", "nan"],
    ["plan-stitch", "scenarios/block_10x10.toml", "--tol-mm", "-1"],
    ["plan-stitch", "scenarios/block_10x10.toml", "--check", "finest"],
    ["frobnicate"],
])
def test_a_bad_option_is_refused_without_heavy_modules(argv):
    rc, imported = modules_after(argv)
    assert rc == 2
    assert imported.isdisjoint(HEAVY), imported & set(HEAVY)


@pytest.mark.parametrize("module", ["stitchsim.studies.robustness", "stitchsim.sweep.spec"])
def test_scipy_stats_is_imported_only_to_sample(module):
    """Latin hypercubes only: importing these modules (the Gymnasium environment imports
    robustness) does not import scipy.stats."""
    code = f"import sys, {module}; print('scipy.stats' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False"


def _stitchsim_imports(path: Path) -> set[str]:
    """The stitchsim modules ``path`` imports, anywhere in it (functions included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return {n for n in names if n.startswith("stitchsim")}


def test_the_scenario_does_not_import_the_insertion():
    """Data flow one way: the insertion reads scenarios, the scenario knows no insertion."""
    imported = _stitchsim_imports(ROOT / "stitchsim" / "scenario.py")
    assert not any(n == "stitchsim.insertion" or n.startswith("stitchsim.insertion.")
                   for n in imported), imported
