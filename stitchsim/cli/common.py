"""What every command shares: the command registry, the checks of options and paths, the
progress bars, and the wording of errors as flags.

Exit codes: 0 success, 1 a simulation or planner that did not converge (or an infeasible
robot plan), 2 bad input (one line on stderr naming the file or argument, no traceback).

Before a command does any work, ``main`` checks every number option (finite, in range:
``NUMBER_OPTIONS``, the same ``stitchsim.config`` checks as scenario fields) and refuses
empty strings for every option and argument (``--json ""`` is an error, not "no JSON").
Library functions name their own parameters in their errors (``run_plan: noise_mm: ...``);
this module alone words them as the command-line flags (``--noise-mm: ...``,
``OPTION_OF_PARAMETER``). No other stitchsim module imports this one.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stitchsim.errors import InputError

#: Most simulations of ``--plan iterative`` (``--max-runs``).
MAX_ITERATIVE_RUNS = 100
#: Most insertions of the whole-stitch optimiser per strategy (``--max-insertions``).
MAX_OPTIMISER_INSERTIONS = 1000
#: Video frames per insertion step in the main job (few: it stays within its time budget).
DEMO_FRAMES_PER_STEP = 3
#: The objects whose main-job video compares the needle-only and counter-traction plans.
THIN_OBJECTS = ("3x10",)
#: Most worker processes (``--workers``).
MAX_WORKERS = 1024
#: Largest exit-error tolerance, target or marker noise (mm; ``--tol-mm``, ``--target-mm``,
#: ``--noise-mm``): ten times the largest unplanned error of Table 1.
MAX_LENGTH_OPTION_MM = 50.0
#: Largest insertion step index (``--step``; the scenario's own count is checked later).
MAX_STEP_OPTION = 100_000

#: Library (function, parameter) -> the command-line flag it comes from: how ``main`` words
#: an InputError that a library function raised about its parameter.
OPTION_OF_PARAMETER: dict[tuple[str, str | None], str] = {
    ("run_plan", "plan"): "--plan",
    ("run_sweep", "dask"): "--dask",
    ("run_sweep", "workers"): "--workers",
    ("run_plan", "noise_mm"): "--noise-mm",
    ("run_plan", "plan_tol_mm"): "--tol-mm",
    ("run_plan", "iterative_tol_mm"): "--tol-mm",
    ("run_plan", "iterative_max_runs"): "--max-runs",
    ("parse_perturbation", "text"): "--perturb",
    ("sample_perturbations", "samples"): "--samples",
    ("sample_perturbations", "spread"): "--spread",
    ("sample_perturbations", "seed"): "--seed",
    ("plot_robustness", "path"): "--plot",
    ("check_matplotlib", None): "--plot",
    ("parse_errors", "text"): "--errors",
    ("calibrate_thickness", "target_mm"): "--target-mm",
    ("parse_size", "text"): "--size",
    ("check_size", "width"): "--size width",
    ("check_size", "height"): "--size height",
    ("RenderSettings", "width"): "--size width",
    ("RenderSettings", "height"): "--size height",
    ("RenderSettings", "camera"): "--camera",
    ("RenderSettings", "fps"): "--fps",
    ("RenderSettings", "frames_per_step"): "--frames-per-step",
    ("RenderSettings", "magnify"): "--magnify",
    ("check_step", "step"): "--step",
    ("select_gl_backend", "name"): "--gl",
    ("check_gl_context", "backend"): "--gl",
    ("convergence_study", "levels"): "--levels",
    ("convergence_study", "plan"): "--plan",
}


def error_line(exc: InputError) -> str:
    """The one line printed for ``exc``: library parameters worded as their flags.

    Args:
        exc: the error.

    Returns:
        ``FLAG: PROBLEM`` where (source, field) is in ``OPTION_OF_PARAMETER``, else
        ``str(exc)``.
    """
    flag = OPTION_OF_PARAMETER.get((exc.source, exc.field)) if exc.source else None
    return f"{flag}: {exc.problem}" if flag else str(exc)


#: How a study's line names each way an insertion ends (``END_REASONS``), in that order.
END_LABELS = {"exit": "exits", "tear": "tears", "left_tissue": "left tissue",
              "exit_not_reached": "no exit", "numerical_failure": "numerical failures"}


def format_ends_header() -> str:
    """The column heads of ``format_ends``."""
    return " ".join(END_LABELS.values())


def format_ends(ends: dict[str, int]) -> str:
    """A study's count of insertion ends (``count_ends``), each under its head.

    Args:
        ends: end reason -> count, with every key of ``END_LABELS``.

    Returns:
        The counts, each right-aligned to its head's width.
    """
    return " ".join(f"{ends[key]:>{len(label)}}" for key, label in END_LABELS.items())


def _render_rule(name: str, integer: bool) -> Callable[[], dict[str, Any]]:
    """The rule of the ``RenderSettings`` field ``name``, read when asked for."""
    def rule() -> dict[str, Any]:
        from stitchsim.config import rule_of
        from stitchsim.render.settings import RenderSettings

        r = rule_of(RenderSettings.__dataclass_fields__[name])
        return {"gt": r.gt, "ge": r.ge, "lt": r.lt, "le": r.le, "integer": integer}
    return rule


def _samples_rule() -> dict[str, Any]:
    from stitchsim.studies.robustness import MAX_SAMPLES  # scipy.stats: only for --samples

    return {"integer": True, "ge": 1, "le": MAX_SAMPLES}


def _levels_rule() -> dict[str, Any]:
    from stitchsim.studies.convergence import MAX_LEVELS

    return {"integer": True, "ge": 2, "le": MAX_LEVELS}


def _grasp_mm_rule() -> dict[str, Any]:
    from stitchsim.scenario import MAX_BLOCK_MM

    return {"ge": 0.0, "le": MAX_BLOCK_MM}


def number_options(dests: set[str] | None = None) -> dict[str, dict[str, Any]]:
    """Option dest -> the checks of ``stitchsim.config.check_number`` (every int and float
    option of every subcommand has one; a test holds the parser to that). ``dests``: only
    these (default all); a rule that reads another module's limit imports it only then.

    Args:
        dests: the option dests wanted (None: all).

    Returns:
        dest -> keyword arguments of ``check_number`` (gt, ge, lt, le, integer), bounds in
        the option's unit (mm for ``*_mm``).
    """
    rules = {
        "noise_mm": {"ge": 0.0, "le": MAX_LENGTH_OPTION_MM},
        "tol_mm": {"gt": 0.0, "le": MAX_LENGTH_OPTION_MM},
        "max_runs": {"integer": True, "ge": 1, "le": MAX_ITERATIVE_RUNS},
        "max_insertions": {"integer": True, "ge": 0, "le": MAX_OPTIMISER_INSERTIONS},
        "target_mm": {"gt": 0.0, "le": MAX_LENGTH_OPTION_MM},
        "grasp_mm": _grasp_mm_rule,
        "samples": _samples_rule,
        "spread": {"ge": 0.0, "lt": 1.0},
        "seed": {"integer": True, "ge": 0, "lt": 2**64},
        "workers": {"integer": True, "ge": 1, "le": MAX_WORKERS},
        "fps": _render_rule("fps", True),
        "frames_per_step": _render_rule("frames_per_step", True),
        "magnify": _render_rule("magnify", False),
        "step": {"integer": True, "ge": 0, "le": MAX_STEP_OPTION},
        "levels": _levels_rule,
    }
    return {dest: rule() if callable(rule) else rule for dest, rule in rules.items()
            if dests is None or dest in dests}


def _flag(action: argparse.Action) -> str:
    longs = [o for o in action.option_strings if o.startswith("--")]
    return (longs or action.option_strings or [action.dest])[0]


def check_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """InputError (naming the flag) for a number option out of range or not finite, or an
    empty string given to any option or argument; run before the command does anything.

    Args:
        parser: the command's subparser.
        args: its parsed arguments.

    Raises:
        InputError: a number out of range or not finite, or an empty string (naming the
            flag).
        RuntimeError: a number option without a rule in ``number_options`` (a defect).
    """
    from stitchsim.config import check_number

    rules = number_options({a.dest for a in parser._actions if a.type in (int, float)})
    for action in parser._actions:
        value = getattr(args, action.dest, None)
        if value is None or isinstance(action, argparse._HelpAction):
            continue
        flag = _flag(action)
        if action.type in (int, float):
            if action.dest not in rules:
                raise RuntimeError(f"{flag}: number option without a range in number_options")
            for v in value if isinstance(value, list) else [value]:
                check_number(v, flag, None, **rules[action.dest])
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str) and not v.strip():
                raise InputError(flag, None, "empty (give a value, or leave the option out)")


#: Options (dest) naming a file a command reads; what it writes must never be one of them.
INPUT_FILE_OPTIONS = ("scenario", "spec", "true_tissue", "from_result", "verdicts")
#: Options (dest) naming a file a command writes (calibrate's --write edits scenario files
#: on purpose and sweep's --plot is a folder: not here).
OUTPUT_FILE_OPTIONS = ("json", "save_result", "markdown", "trajectory", "scene_out",
                       "output", "write", "plot")


def _is_stitchsim_result(path: Path) -> bool:
    """True if ``path`` is a stored result (an .npz with the result's meta array)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            return "meta.npy" in archive.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def output_files(command_name: str, args: argparse.Namespace) -> list[tuple[str, Path]]:
    """(flag, path) of every file the command will write, the .npz that plan-stitch writes
    beside its --json included.

    Args:
        command_name: the command.
        args: its parsed arguments.

    Returns:
        (flag as printed, path) pairs, in ``OUTPUT_FILE_OPTIONS`` order.
    """
    outputs = []
    for dest in OUTPUT_FILE_OPTIONS:
        if command_name == "calibrate" and dest == "write":
            continue
        if command_name in ("sweep", "demo") and dest == "plot":
            continue
        value = getattr(args, dest, None)
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str) and v:
                outputs.append((f"--{dest.replace('_', '-')}", Path(v)))
    if command_name == "plan-stitch" and getattr(args, "json", None):
        outputs.append(("--json (its stored result beside it)",
                        Path(args.json).with_suffix(".npz")))
    return outputs


def input_files(args: argparse.Namespace) -> list[tuple[str, Path]]:
    """(flag, path) of every file the command reads (a plan-stitch JSON's stored result
    included).

    Args:
        args: the command's parsed arguments.

    Returns:
        (flag as printed, path) pairs, in ``INPUT_FILE_OPTIONS`` order.
    """
    import json

    inputs = []
    for dest in INPUT_FILE_OPTIONS:
        value = getattr(args, dest, None)
        flag = dest if dest in ("scenario", "spec") else f"--{dest.replace('_', '-')}"
        for v in value if isinstance(value, list) else [value]:
            if not (isinstance(v, str) and v):
                continue
            inputs.append((flag, Path(v)))
            if dest == "from_result" and Path(v).suffix == ".json":
                try:
                    name = json.loads(Path(v).read_text()).get("result_file")
                except (OSError, ValueError, AttributeError):
                    continue
                if isinstance(name, str) and name:
                    inputs.append((f"{flag} (its result_file)", Path(v).parent / name))
    return inputs


def check_paths(command_name: str, args: argparse.Namespace) -> None:
    """InputError, before any work, for an output that is a folder, is one of the command's
    inputs, is also another output, or (plan-stitch's .npz beside --json) would overwrite a
    file that is not a stitchsim result: inputs the tool did not write are never changed.

    Args:
        command_name: the command.
        args: its parsed arguments.

    Raises:
        InputError: the first such output (naming its flag and path).
    """
    def key(path: Path) -> str:
        return os.path.realpath(path)

    inputs = {key(path): (flag, path) for flag, path in input_files(args)}
    written: dict[str, str] = {}
    for flag, path in output_files(command_name, args):
        if path.is_dir():
            raise InputError(f"{flag}: {path}: is a directory")
        k = key(path)
        if k in inputs:
            raise InputError(f"{flag}: {path}: is the input {inputs[k][0]} ({inputs[k][1]}); "
                             "an input is never overwritten")
        if k in written:
            raise InputError(f"{flag}: {path}: also written as {written[k]}; give two files")
        written[k] = flag
        if flag.startswith("--json (") and path.exists() and not _is_stitchsim_result(path):
            raise InputError(f"--json: {path} exists beside it and is not a stitchsim "
                             "result; it is never overwritten (move it, or name another "
                             "--json)")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2) instead of usage + error."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.commands: dict[str, argparse.ArgumentParser] = {}

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


Command = tuple[str, Callable[[argparse.ArgumentParser], None],
                Callable[[argparse.Namespace], int]]
COMMANDS: dict[str, Command] = {}


def command(name: str, help_text: str, setup: Callable[[argparse.ArgumentParser], None]):
    """Register ``func`` as the subcommand ``name`` with arguments from ``setup``.

    Args:
        name: the subcommand's name.
        help_text: its one-line help.
        setup: adds its arguments to its subparser.

    Returns:
        A decorator that registers the command function (returning its exit code) and
        returns it unchanged.
    """
    def decorator(func: Callable[[argparse.Namespace], int]):
        COMMANDS[name] = (help_text, setup, func)
        return func
    return decorator


def _bar(label: str, quiet: bool = False):
    """Progress on stderr: a bar on a terminal, a line every 10 s in a log (``--quiet``:
    none)."""
    from stitchsim.progress import ProgressBar

    return ProgressBar(label, enabled=False if quiet else None)


class _Bars:
    """One progress bar at a time for a command of several runs: ``bars(label)`` closes the
    previous run's bar (its last state is written) and opens the next."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bar = None

    def __call__(self, label: str):
        self.close()
        self.bar = _bar(label, self.quiet)
        return self.bar

    def log(self, line: str) -> None:
        """Print a result line below the bar."""
        self.close()
        print(line)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _true_tissue(args: argparse.Namespace, scenario):
    """The --true-tissue / --perturb tissue, or None (the nominal model is exact)."""
    from stitchsim.planning.runner import parse_perturbation, perturbed
    from stitchsim.scenario import load_scenario

    if args.true_tissue is not None and args.perturb is not None:
        raise InputError("--true-tissue and --perturb: give one of them")
    if args.true_tissue is not None:
        return load_scenario(args.true_tissue)
    if args.perturb is not None:
        return perturbed(scenario, parse_perturbation(args.perturb))
    return None


def _plan_arguments(p: argparse.ArgumentParser) -> None:
    from stitchsim.planning.names import PLANS

    p.add_argument("--plan", default="none", choices=PLANS, help="path planner (default none)")
    p.add_argument("--true-tissue", metavar="OTHER.toml",
                   help="the tissue actually cut (its own parameters); the plan uses SCENARIO")
    p.add_argument("--perturb", metavar="lam=+0.3,mu=-0.2,...",
                   help="true tissue = SCENARIO with relative changes of lam, mu, friction, "
                        "cutting, thickness")
    p.add_argument("--noise-mm", type=float, default=0.0,
                   help="closed-loop: measurement noise of the exit marker (std, mm)")
