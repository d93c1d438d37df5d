"""Package data: the robot models and the paper scenarios ship inside the package, so a
non-editable install (a wheel built from pyproject.toml) runs a scenario and builds the
robot scene without the repository."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

from stitchsim.package_data import MODELS_DIR, SCENARIOS_DIR
from tests.sweep_support import CHEAP_BASE

ROOT = Path(__file__).resolve().parents[1]
PAPER_OBJECTS = ("10x10", "5x10", "4x10", "3x10")


def test_the_package_data_are_the_repository_folders():
    """stitchsim/models and stitchsim/scenarios are the top-level folders (one copy)."""
    assert (ROOT / "stitchsim" / "models").resolve() == (ROOT / "models").resolve()
    assert (ROOT / "stitchsim" / "scenarios").resolve() == (ROOT / "scenarios").resolve()
    assert {p.name for p in MODELS_DIR.glob("*.xml")} >= {"panda.xml", "scene.xml",
                                                          "scene_template.xml"}
    for key in PAPER_OBJECTS:
        assert (SCENARIOS_DIR / f"block_{key}.toml").is_file()


def _copy_source(dest: Path) -> None:
    """What a wheel is built from (a copy, so that the build leaves nothing in the tree)."""
    dest.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("models", "scenarios"):
        shutil.copytree(ROOT / name, dest / name, ignore=ignore)
    shutil.copytree(ROOT / "stitchsim", dest / "stitchsim", symlinks=True, ignore=ignore)


def test_a_non_editable_install_runs_a_scenario_and_builds_the_scene(tmp_path):
    pytest.importorskip("setuptools", minversion="77")  # the [test] extra brings it
    source = tmp_path / "source"
    _copy_source(source)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; "
                                "print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # this environment's packages (numpy, MuJoCo, pip, setuptools, ...) without its
    # editable stitchsim: a path line of a .pth file adds the folder, not its .pth files
    here = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "outer.pth").write_text("\n".join(sorted(here)) + "\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--ignore-installed", "--no-index", str(source)],
                   check=True, cwd=tmp_path, env=env, timeout=600)
    shutil.rmtree(source)  # the installed copy must not need it

    work = tmp_path / "work"
    work.mkdir()
    (work / "small.toml").write_text(CHEAP_BASE)
    run = subprocess.run([str(venv / "bin" / "stitchsim"), "run", "small.toml", "--json",
                          "out.json", "--quiet"], cwd=work, env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert json.loads((work / "out.json").read_text())["exit_error_mm"] > 0

    check = textwrap.dedent("""
        import stitchsim
        from stitchsim.package_data import MODELS_DIR, SCENARIOS_DIR
        from stitchsim.robot.scene import DEFAULT_SCENARIO_FILE, build_scenario_scene
        from stitchsim.scenario import load_scenario
        assert "site-packages" in stitchsim.__file__, stitchsim.__file__
        assert "site-packages" in str(MODELS_DIR), MODELS_DIR
        for key in ("10x10", "5x10", "4x10", "3x10"):
            load_scenario(SCENARIOS_DIR / f"block_{key}.toml")
        scene = build_scenario_scene(load_scenario(DEFAULT_SCENARIO_FILE))
        print(scene.model.nbody)
    """)
    out = subprocess.run([str(python), "-c", check], cwd=work, env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip().splitlines()[-1]) > 10
