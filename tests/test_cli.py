"""The command line: numbers and empty strings refused before any work, library errors
worded as flags by the cli package alone, numpy warnings kept off the terminal,
python -m stitchsim."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import stitchsim.cli as cli
from stitchsim.errors import InputError
from tests.sweep_support import CHEAP_BASE, cli_env

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "stitchsim"


@pytest.fixture
def small(tmp_path, monkeypatch):
    """A cheap scenario file; any simulation started fails the test."""
    import stitchsim.planning.runner
    import stitchsim.studies.calibration
    import stitchsim.studies.robustness
    import stitchsim.studies.table2

    def no_work(*args, **kwargs):
        raise AssertionError("the command started a simulation")

    for module in (stitchsim.planning.runner, stitchsim.studies.robustness,
                   stitchsim.studies.table2, stitchsim.studies.calibration):
        monkeypatch.setattr(module, "simulate", no_work)
    monkeypatch.setattr(stitchsim.planning.runner, "iterative_plan", no_work)
    path = tmp_path / "small.toml"
    path.write_text(CHEAP_BASE)
    return str(path)


def one_error_line(capsys, argv) -> str:
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("stitchsim: error: ")
    return lines[0].removeprefix("stitchsim: error: ")


@pytest.mark.parametrize("argv, line", [
    (["run", "{s}", "--noise-mm", "nan"], "--noise-mm: must be finite, got nan"),
    (["run", "{s}", "--plan", "closed-loop", "--noise-mm", "-0.1"],
     "--noise-mm: must be in [0, 50], got -0.1"),
    (["run", "{s}", "--tol-mm", "inf"], "--tol-mm: must be finite, got inf"),
    (["run", "{s}", "--max-runs", "100000"], "--max-runs: must be in [1, 100], got 100000"),
    (["feasibility", "{s}", "--noise-mm", "nan"], "--noise-mm: must be finite, got nan"),
    (["robustness", "{s}", "--noise-mm", "nan"], "--noise-mm: must be finite, got nan"),
    (["robustness", "{s}", "--samples", str(10**12)],
     "--samples: must be in [1, 100000], got 1000000000000"),
    (["robustness", "{s}", "--spread", "nan"], "--spread: must be finite, got nan"),
    (["robustness", "{s}", "--seed", "-1"], "--seed: must be in [0, 1.84467e+19), got -1"),
    (["robustness", "{s}", "--workers", "0"], "--workers: must be in [1, 1024], got 0"),
    (["calibrate", "{s}", "--target-mm=-inf"], "--target-mm: must be finite, got -inf"),
    (["table2", "{s}", "--errors", "0.3,nan"],
     "--errors: expected finite numbers > -1 separated by commas, got '0.3,nan'"),
    (["render", "{s}", "-o", "x.mp4", "--magnify", "nan"], "--magnify: must be finite, got nan"),
    (["render", "{s}", "-o", "x.mp4", "--fps", "1000"], "--fps: must be in [1, 240], got 1000"),
    (["sweep", "{s}", "-o", "x.csv", "--workers", "-2"], "--workers: must be in [1, 1024], got -2"),
    (["run", "{s}", "--perturb", ""], "--perturb: empty (give a value, or leave the option out)"),
    (["run", "{s}", "--json", ""], "--json: empty (give a value, or leave the option out)"),
    (["run", "{s}", "--save-result", " "], "--save-result: empty"),
    (["run", "{s}", "--true-tissue", ""], "--true-tissue: empty"),
    (["table1", "--markdown", ""], "--markdown: empty"),
    (["robustness", "{s}", "--plot", ""], "--plot: empty"),
    (["feasibility", "{s}", "--trajectory", ""], "--trajectory: empty"),
    (["demo", "--out", ""], "--out: empty"),
    (["run", "{s}", "--tol-mm", "1e300"], "--tol-mm: must be in (0, 50], got 1e+300"),
    (["run", "{s}", "--noise-mm", "1e17"], "--noise-mm: must be in [0, 50]"),
    (["calibrate", "{s}", "--write", ""], "--write: empty"),
])
def test_bad_numbers_and_empty_strings_are_one_line_before_any_work(small, capsys, argv, line):
    argv = [a.replace("{s}", small) for a in argv]
    assert one_error_line(capsys, argv).startswith(line)


def test_every_number_option_of_every_command_has_a_range():
    rules = cli.number_options()
    parser = cli.build_parser()
    seen = set()
    for name, command in parser.commands.items():
        for action in command._actions:
            if action.type in (int, float):
                assert action.dest in rules, f"{name} {action.option_strings}"
                rule = rules[action.dest]
                # both bounds: no number option is unbounded above (nor below)
                assert rule.get("le") is not None or rule.get("lt") is not None, action.dest
                assert rule.get("ge") is not None or rule.get("gt") is not None, action.dest
                seen.add(action.dest)
    assert seen >= {"noise_mm", "tol_mm", "max_runs", "target_mm", "samples", "spread",
                    "seed", "workers", "fps", "frames_per_step", "magnify", "step"}


def test_library_errors_name_parameters_and_the_cli_words_them_as_flags():
    from stitchsim.planning.runner import parse_perturbation, run_plan
    from stitchsim.render.settings import RenderSettings, parse_size
    from stitchsim.scenario import scenario_from_dict
    from stitchsim.studies.robustness import sample_perturbations
    from stitchsim.studies.table2 import parse_errors

    scenario = scenario_from_dict({"tissue": {"width_mm": 50.0, "height_mm": 25.0}})
    cases = [
        (lambda: run_plan(scenario, "none", noise_mm=-1.0), "run_plan", "noise_mm",
         "--noise-mm: must be >= 0, got -1.0"),
        (lambda: run_plan(scenario, "none", noise_mm=float("nan")), "run_plan", "noise_mm",
         "--noise-mm: must be finite, got nan"),
        (lambda: run_plan(scenario, "fast"), "run_plan", "plan",
         "--plan: must be one of none, open-loop, iterative, closed-loop, got 'fast'"),
        (lambda: run_plan(scenario, "iterative", iterative_max_runs=0), "run_plan",
         "iterative_max_runs", "--max-runs: must be >= 1, got 0"),
        (lambda: parse_perturbation("lam=0.1,lam=0.2"), "parse_perturbation", "text",
         "--perturb: lam given twice"),
        (lambda: sample_perturbations(10**12, 0.3), "sample_perturbations", "samples",
         "--samples: must be in [1, 100000], got 1000000000000"),
        (lambda: sample_perturbations(4, 1.0), "sample_perturbations", "spread",
         "--spread: must be in [0, 1), got 1.0"),
        (lambda: parse_errors("0.3,-2"), "parse_errors", "text", "--errors: expected"),
        (lambda: RenderSettings(fps=0), "RenderSettings", "fps",
         "--fps: must be in [1, 240], got 0"),
        (lambda: parse_size("641x480"), "check_size", "width",
         "--size width: must be even (H.264), got 641"),
    ]
    for call, source, field, line in cases:
        with pytest.raises(InputError) as info:
            call()
        assert (info.value.source, info.value.field) == (source, field)
        assert "--" not in str(info.value), str(info.value)
        assert cli.error_line(info.value).startswith(line)
    # errors about files keep their one line as it is
    exc = InputError("a.toml", "tissue.height_mm", "must be > 0, got -3.0")
    assert cli.error_line(exc) == "a.toml: tissue.height_mm: must be > 0, got -3.0"


def _python_files():
    return sorted(p for p in PACKAGE.rglob("*.py"))


def test_no_library_module_imports_the_cli():
    """Library code must not depend on the command line (it words errors as flags)."""
    offenders = []
    for path in _python_files():
        if (path.name == "__main__.py" and path.parent == PACKAGE) or \
                path.parent == PACKAGE / "cli":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                module = node.module or ""
                names = [module] + [f"{module}.{a.name}" for a in node.names]
            if any(n == "stitchsim.cli" or n.startswith("stitchsim.cli.") for n in names):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []


#: Modules allowed to word an InputError as a flag: the command line's, and the render
#: subcommand's own argument handling (argparse set-up and checks of its flags, called only
#: by the command line).
FLAG_WORDING_ALLOWED = {"cli/__init__.py", "cli/__main__.py", "cli/common.py", "cli/run.py",
                        "cli/studies.py", "cli/plan.py", "cli/robot.py", "render/command.py"}


def test_library_modules_do_not_word_errors_as_flags():
    offenders = []
    for path in _python_files():
        if str(path.relative_to(PACKAGE)) in FLAG_WORDING_ALLOWED:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if (isinstance(node, ast.Call) and getattr(node.func, "id", "") == "InputError"
                    and node.args):
                first = node.args[0]
                text = (first.value if isinstance(first, ast.Constant) else
                        first.values[0].value if isinstance(first, ast.JoinedStr) and
                        first.values and isinstance(first.values[0], ast.Constant) else "")
                if isinstance(text, str) and text.startswith("--"):
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []


def test_numpy_warnings_never_reach_the_terminal(tmp_path):
    """A command whose numbers overflow and then diverges prints its one error line only."""
    script = textwrap.dedent("""
        import sys, warnings
        import numpy as np
        import stitchsim.cli as cli
        from stitchsim.errors import ConvergenceError

        def diverging(args):
            big = np.exp(np.float64(1000.0))  # overflow
            _ = np.float64(0.0) / np.float64(0.0)  # invalid
            warnings.warn("a RuntimeWarning from a library", RuntimeWarning)
            raise ConvergenceError(f"Newton diverged at step 3 (|r| = {big})")

        help_text, setup, _ = cli.COMMANDS["run"]
        cli.COMMANDS["run"] = (help_text, setup, diverging)
        sys.exit(cli.main(["run", sys.argv[1]]))
    """)
    path = tmp_path / "s.toml"
    path.write_text(CHEAP_BASE)
    out = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True,
                         text=True, env=cli_env(), cwd=tmp_path, timeout=120)
    assert out.returncode == 1
    assert out.stderr.splitlines() == [
        "stitchsim: did not converge: Newton diverged at step 3 (|r| = inf)"]


def test_python_dash_m_stitchsim_is_the_cli():
    out = subprocess.run([sys.executable, "-m", "stitchsim", "--version"], capture_output=True,
                         text=True, env=cli_env(), timeout=120)
    assert out.returncode == 0 and out.stdout.startswith("stitchsim ")


def test_a_command_writing_to_a_log_shows_progress_as_plain_lines(tmp_path, capsys):
    """stderr is not a terminal here (as in ``stitchsim run S.toml 2> log``)."""
    path = tmp_path / "s.toml"
    path.write_text(CHEAP_BASE)
    assert cli.main(["run", str(path)]) == 0
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert lines and all(line.startswith("cheap [none]: ") for line in lines), lines
    assert "\r" not in err and "\033" not in err
