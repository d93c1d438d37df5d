"""Command-line interface: argument parsing, printing and exit codes; no physics.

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
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stitchsim import __version__
from stitchsim.errors import ConvergenceError, InputError
from stitchsim.robot.arm_option import add_robot_argument, apply_robot_argument

#: Most simulations of ``--plan iterative`` (``--max-runs``).
MAX_ITERATIVE_RUNS = 100
#: Most insertions of the whole-stitch optimiser per strategy (``--max-insertions``).
MAX_OPTIMISER_INSERTIONS = 1000
#: Video frames per insertion step in the main job (3: it stays within its 5 minutes).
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
    """The one line printed for ``exc``: library parameters worded as their flags."""
    flag = OPTION_OF_PARAMETER.get((exc.source, exc.field)) if exc.source else None
    return f"{flag}: {exc.problem}" if flag else str(exc)


#: How a study's line names each way an insertion ends (``END_REASONS``), in that order.
END_LABELS = {"exit": "exits", "tear": "tears", "left_tissue": "left tissue",
              "exit_not_reached": "no exit", "numerical_failure": "numerical failures"}


def format_ends_header() -> str:
    """The column heads of ``format_ends``."""
    return " ".join(END_LABELS.values())


def format_ends(ends: dict[str, int]) -> str:
    """A study's count of insertion ends (``count_ends``), each under its head."""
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
    these (default all); a rule that reads another module's limit imports it only then."""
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
    empty string given to any option or argument; run before the command does anything."""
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
    beside its --json included."""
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
    included)."""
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
    file that is not a stitchsim result: inputs the tool did not write are never changed."""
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
    """Register ``func`` as the subcommand ``name`` with arguments from ``setup``."""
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


# ----------------------------------------------------------------------- run
def _setup_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file")
    _plan_arguments(p)
    p.add_argument("--json", metavar="OUT.json", help="write the result as JSON")
    p.add_argument("--save-result", metavar="OUT.npz",
                   help="store the full result (fields per step) for render/feasibility")
    p.add_argument("--tol-mm", type=float, default=None,
                   help="plan tolerance on the exit error (default 0.05 mm; iterative 0.001 mm)"
                        "; a plan that misses it exits 1")
    p.add_argument("--max-runs", type=int, default=4,
                   help="iterative: at most this many simulations (default 4)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


@command("run", "simulate one needle insertion (paper Algorithm 1), optionally planned",
         _setup_run)
def cmd_run(args: argparse.Namespace) -> int:
    from stitchsim.planning.names import ITERATIVE_TOL_MM, PLAN_TOL_MM
    from stitchsim.results import check_writable, save_result, write_json
    from stitchsim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    true = _true_tissue(args, scenario)
    for out in (args.json, args.save_result):
        if out:
            check_writable(out)
    # the model, after the checks
    from stitchsim.planning.runner import plan_failure_message, run_plan

    with _bar(f"{scenario.name} [{args.plan}]", args.quiet) as bar:
        result = run_plan(scenario, args.plan, progress=bar, true_tissue=true,
                          noise_mm=args.noise_mm, log=None if args.quiet else print,
                          iterative_max_runs=args.max_runs,
                          plan_tol_mm=PLAN_TOL_MM if args.tol_mm is None else args.tol_mm,
                          iterative_tol_mm=ITERATIVE_TOL_MM if args.tol_mm is None
                          else args.tol_mm)
    if args.json:
        write_json(args.json, result.to_dict())
    if args.save_result:
        save_result(result, args.save_result)
    if not args.quiet:
        print(f"{result.scenario.name}: plan {result.plan}, {len(result.steps)} steps, "
              f"{sum(s.newton_iterations for s in result.steps)} Newton iterations, "
              f"{result.wall_time_s:.1f} s")
        print(f"  exit point   X = {result.exit_point_mm[0]:.3f} mm (desired "
              f"{result.desired_exit_mm[0]:.3f} mm)")
        print(f"  exit error   {result.exit_error_mm:.4f} mm reference (under-bite "
              f"{result.underbite_mm:+.4f} mm), {result.exit_error_deformed_mm:.4f} mm deformed")
        print(f"  track depth  {result.track_depth_mm:.3f} mm under the surface (needle "
              f"radius {result.scenario.needle.radius_mm:g} mm)")
        load = result.tissue_load
        if load is not None and load.min_subcell_jacobian is not None:
            print(f"  det F        smallest {load.min_jacobian:.3f} over the cells, "
                  f"{load.min_subcell_jacobian:.3f} over their sub-cells")
        report = result.report
        if report is not None and report.iterative_errors_mm is not None:
            print("  iterative    " + ", ".join(f"{e:.5f}" for e in
                                               report.iterative_errors_mm) + " mm")
        if report is not None and report.nominal_exit_error_mm is not None:
            print(f"  on the nominal model the plan gave {report.nominal_exit_error_mm:.4f} mm")
    if result.tissue_load is not None and result.tissue_load.folds:
        print(f"stitchsim: warning: {result.tissue_load.fold_message()}", file=sys.stderr)
    failure = plan_failure_message(result)
    if failure:
        print(f"stitchsim: {failure}", file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------ calibrate
def _setup_calibrate(p: argparse.ArgumentParser) -> None:
    from stitchsim.studies.calibration import PAPER_UNPLANNED_10X10_MM

    p.add_argument("scenario", help="scenario to calibrate on (the paper: block_10x10.toml)")
    p.add_argument("--target-mm", type=float, default=PAPER_UNPLANNED_10X10_MM,
                   help=f"unplanned exit error to match (default {PAPER_UNPLANNED_10X10_MM}, "
                        "Table 1)")
    p.add_argument("--write", nargs="*", default=[], metavar="SCENARIO.toml",
                   help="scenario files to write the calibrated thickness_mm into")
    p.add_argument("--quiet", action="store_true")


@command("calibrate", "calibrate thickness_mm against the paper's unplanned 10x10 error",
         _setup_calibrate)
def cmd_calibrate(args: argparse.Namespace) -> int:
    from stitchsim.scenario import load_scenario
    from stitchsim.studies.calibration import calibrate_thickness, write_thickness

    scenario = load_scenario(args.scenario)
    for path in args.write:  # validate every file before the long work
        load_scenario(path)
    bars = _Bars(args.quiet)
    cal = calibrate_thickness(scenario, args.target_mm, log=None if args.quiet else bars.log,
                              progress=bars)
    bars.close()
    print(f"calibrated thickness_mm = {cal.thickness_mm:.4f} (unplanned exit error "
          f"{cal.exit_error_mm:.4f} mm, target {cal.target_mm} mm, {len(cal.evaluations)} runs)")
    note = (f"calibrated by 'stitchsim calibrate {args.scenario}' to "
            f"{cal.target_mm} mm unplanned error")
    for path in args.write:
        write_thickness(path, cal.thickness_mm, note)
        print(f"  wrote {path}")
    return 0


# --------------------------------------------------------------------- table1
def _setup_table1(p: argparse.ArgumentParser) -> None:
    from stitchsim.studies.convergence import REFINEMENTS

    p.add_argument("--scenarios", default="scenarios", metavar="DIR",
                   help="folder with block_10x10.toml ... block_3x10.toml (default scenarios)")
    p.add_argument("--json", metavar="OUT.json")
    p.add_argument("--markdown", metavar="OUT.md")
    p.add_argument("--verdicts", metavar="VERDICT.json", default=None,
                   help="the stored centre-only verdicts (default docs/centre_only_verdict"
                        ".json, written by 'stitchsim centre-verdict')")
    p.add_argument("--refine", default=None, choices=REFINEMENTS,
                   help="also every column at the next finer level (this halving: "
                        "background is the one the needle zone allows), its difference "
                        "shown as +-, and the plans executed on the finer model")
    p.add_argument("--quiet", action="store_true")


def run_table1(args: argparse.Namespace):
    from stitchsim.results import atomic_write_bytes, check_writable, write_json
    from stitchsim.studies.table1 import format_markdown, format_table, paper_scenarios, table1
    from stitchsim.studies.verdict import VERDICT_FILE, read_verdicts

    for out in (args.json, args.markdown):
        if out:
            check_writable(out)
    verdict_file = getattr(args, "verdicts", None) or VERDICT_FILE
    if getattr(args, "verdicts", None) and not Path(verdict_file).is_file():
        raise InputError(f"--verdicts: {verdict_file}: file not found")
    scenarios = paper_scenarios(args.scenarios)
    verdicts, refused = read_verdicts(verdict_file, scenarios)
    for line in refused:
        print(f"  {line}")
    with _bar("Table 1 (4 objects: unplanned, planned, counter-traction)", args.quiet) as bar:
        rows = table1(scenarios, progress=bar, verdicts=verdicts,
                      refine=getattr(args, "refine", None))
    print("Table 1: exit error (mm), unplanned vs planned (open-loop), ours beside the paper's;"
          " the centre-only best (stored verdict) and the plan with counter-traction")
    print(format_table(rows))
    for r in rows:
        if r.failure:
            print(f"  {r.object}: {r.failure}")
        if r.finer_failure:
            print(f"  {r.object}, finer level: {r.finer_failure}")
    if args.json:
        write_json(args.json, {"rows": [r.to_dict() for r in rows]})
    if args.markdown:
        atomic_write_bytes(args.markdown, format_markdown(rows).encode())
    return rows


@command("table1", "the paper's Table 1: four objects, unplanned vs planned", _setup_table1)
def cmd_table1(args: argparse.Namespace) -> int:
    rows = run_table1(args)
    return 1 if any(r.failure for r in rows) else 0


# ------------------------------------------------------------------- converge
def _setup_converge(p: argparse.ArgumentParser) -> None:
    from stitchsim.planning.names import PLANS
    from stitchsim.studies.convergence import REFINEMENTS

    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--levels", type=int, default=3,
                   help="resolutions: the scenario's, then each with the spacings and the "
                        "step halved again (default 3)")
    p.add_argument("--plan", default="none", choices=PLANS, help="path planner (default none)")
    p.add_argument("--refine", default="all", choices=REFINEMENTS,
                   help="what each level halves: all (both spacings and the step, default), "
                        "spacings, background or needle-zone")
    p.add_argument("--json", metavar="OUT.json", help="write the study as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress")


@command("converge", "is the exit error converged? the scenario at successively halved "
         "spacings and step", _setup_converge)
def cmd_converge(args: argparse.Namespace) -> int:
    from stitchsim.results import check_writable, write_json
    from stitchsim.scenario import load_scenario
    from stitchsim.studies.convergence import check_levels, convergence_study

    scenario = load_scenario(args.scenario)
    check_levels(scenario, args.levels, args.refine)
    if args.json:
        check_writable(args.json)
    bars = _Bars(args.quiet)
    log = None if args.quiet else (lambda line: _stderr(bars, line))
    study = convergence_study(scenario, args.levels, args.plan, args.refine,
                              progress=bars, log=log)
    bars.close()
    print(f"{scenario.name} [{args.plan}]: exit error (mm) per resolution (halving: "
          f"{args.refine})")
    print(f"  {'level':>5}  {'spacing':>8}  {'needle':>7}  {'step':>6}  {'particles':>9}  "
          f"{'exit error':>10}  {'depth':>6}  {'time':>7}")
    for lv in study.levels:
        value = "failed" if lv.exit_error_mm is None else f"{lv.exit_error_mm:.4f}"
        depth = "" if lv.track_depth_mm is None else f"{lv.track_depth_mm:.2f}"
        print(f"  {lv.level:>5}  {lv.spacing_mm:>8.4g}  {lv.needle_spacing_mm:>7.4g}  "
              f"{lv.step_rad:>6.4g}  {lv.particles:>9}  {value:>10}  {depth:>6}  "
              f"{lv.wall_time_s:>6.1f}s")
    if study.order is not None:
        print(f"  observed order {study.order:.2f}, Richardson estimate "
              f"{study.estimate_mm:.4f} mm")
    if study.default_error_mm is not None:
        print(f"  resolution error of level 0: {study.default_error_mm:.4f} mm")
    if study.plan_on_finer_mm is not None:
        finer = study.levels[1]
        print(f"  the level-0 plan executed on the model at spacing {finer.spacing_mm:g} / "
              f"{finer.needle_spacing_mm:g} mm: {study.plan_on_finer_mm:.4f} mm")
    print(study.verdict())
    if args.json:
        write_json(args.json, study.to_dict())
    return 0 if study.converged else 1


def _stderr(bars: _Bars, line: str) -> None:
    """A result line on stderr below the progress bar (progress stays off stdout)."""
    bars.close()
    print(line, file=sys.stderr, flush=True)


# --------------------------------------------------------------------- table2
def _setup_table2(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default="scenarios/block_10x10.toml",
                   help="nominal scenario (default scenarios/block_10x10.toml)")
    p.add_argument("--errors", default="0.3,0.45,0.6,0.8",
                   help="stiffness errors s of the true tissue, comma-separated (each > -1)")
    p.add_argument("--json", metavar="OUT.json")


@command("table2", "the shape of the paper's Table 2: open-loop reduction vs model error",
         _setup_table2)
def cmd_table2(args: argparse.Namespace) -> int:
    from stitchsim.results import check_writable, write_json
    from stitchsim.scenario import load_scenario
    from stitchsim.studies.table2 import (
        PAPER_TABLE2_MM,
        count_row_ends,
        mismatch_scan,
        parse_errors,
    )

    errors = parse_errors(args.errors)
    scenario = load_scenario(args.scenario)
    if args.json:
        check_writable(args.json)
    rows = mismatch_scan(scenario, errors)
    if args.json:
        write_json(args.json, {"scenario": scenario.name, "paper_table2_mm": PAPER_TABLE2_MM,
                               "rows": [r.to_dict() for r in rows],
                               "ends": count_row_ends(rows)})
    return 0


# ----------------------------------------------------------------- robustness
def _setup_robustness(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="nominal scenario TOML file")
    p.add_argument("--samples", type=int, default=16, help="true tissues drawn (default 16)")
    p.add_argument("--spread", type=float, default=0.3,
                   help="relative parameter error bound (default 0.3 = +-30 %%)")
    p.add_argument("--seed", type=int, default=0, help="Latin hypercube seed (default 0)")
    p.add_argument("--noise-mm", type=float, default=0.0,
                   help="closed-loop marker measurement noise (std, mm)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--json", metavar="OUT.json")
    p.add_argument("--plot", metavar="OUT.png", help="exit error vs each parameter's error")
    p.add_argument("--grasp-mm", type=float, default=None, metavar="X",
                   help="counter-traction: the planned strategies with forceps holding the "
                        "top surface at x = X mm (jaws 3 mm; default: the scenario's "
                        "[grasp], else none)")
    p.add_argument("--quiet", action="store_true")


@command("robustness", "exit errors of none / open-loop / closed-loop on wrong tissue models",
         _setup_robustness)
def cmd_robustness(args: argparse.Namespace) -> int:
    from stitchsim.results import check_writable, write_json
    from stitchsim.scenario import load_scenario
    from stitchsim.studies.robustness import plot_robustness, robustness, sample_perturbations

    scenario = load_scenario(args.scenario)
    grasp = None
    if args.grasp_mm is not None:
        try:
            grasp = scenario.with_values(**{"grasp.position_mm": args.grasp_mm}).grasp
        except InputError as exc:
            raise InputError(f"--grasp-mm: {exc.problem}") from None
    sample_perturbations(args.samples, args.spread, args.seed)  # validates the arguments
    for out in (args.json, args.plot):
        if out:
            check_writable(out)
    if args.plot:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise InputError("--plot needs matplotlib: pip install 'stitchsim[plot]'") from None
    with _bar(f"{scenario.name} robustness", args.quiet) as bar:
        study = robustness(scenario, args.samples, args.spread, args.seed, args.noise_mm,
                           args.workers, progress=bar, grasp=grasp)
    print(f"{scenario.name}: {args.samples} true tissues, parameters off by up to "
          f"+-{100 * args.spread:.0f} % (nominal plan {study.nominal_plan_error_mm:.4f} mm)")
    if study.grasp is not None:
        print(f"  open-loop and closed-loop with counter-traction: forceps at "
              f"{study.grasp.position_mm:.2f} mm (none: the needle alone)")
    if study.nominal_plan_over_limit:
        print(f"  the nominal plan does not meet its limits: {study.nominal_plan_over_limit}")
    print(f"{'strategy':>12} | {'median mm':>9} {'90th mm':>9} {'worst mm':>9} | "
          f"{format_ends_header()}")
    for name, s in study.summary().items():
        stats = (f"{s['median_mm']:9.4f} {s['p90_mm']:9.4f} {s['worst_mm']:9.4f}"
                 if s["runs"] else f"{'-':>9} {'-':>9} {'-':>9}")
        print(f"{name:>12} | {stats} | {format_ends(s['ends'])}")
        if s["over_force_limit"]:
            print(f"{'':>12}   {s['over_force_limit']} runs over the grasp force limit "
                  f"{study.grasp.force_limit_N:g} N")
    if args.json:
        write_json(args.json, study.to_dict())
    if args.plot:
        plot_robustness(study, args.plot)
    return 0


# ---------------------------------------------------------------- plan-stitch
def _setup_plan_stitch(p: argparse.ArgumentParser) -> None:
    from stitchsim.planning.names import STITCH_TOL_MM as DEFAULT_TOL_MM

    p.add_argument("scenario", help="scenario TOML file (with [grasp]: that grasp only)")
    p.add_argument("--no-grasp", action="store_true",
                   help="centre motion only (no second instrument)")
    p.add_argument("--tol-mm", type=float, default=DEFAULT_TOL_MM,
                   help=f"exit error to reach (default {DEFAULT_TOL_MM} mm)")
    p.add_argument("--max-insertions", type=int, default=20,
                   help="insertions the whole-stitch optimiser may use per strategy "
                        "(default 20; 0: aim rule only)")
    p.add_argument("--json", metavar="OUT.json",
                   help="the chosen plan (strategy, exit_error_mm, grasp, needle and grasp "
                        "poses, every strategy tried); its insertion is stored beside it "
                        "as OUT.npz, which feasibility/render --from-result OUT.json read")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


@command("plan-stitch", "where must the needle go, and is a second instrument needed?",
         _setup_plan_stitch)
def cmd_plan_stitch(args: argparse.Namespace) -> int:
    from stitchsim.planning.plan_stitch import plan_stitch
    from stitchsim.results import check_writable, save_result, write_json
    from stitchsim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.json:
        check_writable(args.json)
        if Path(args.json).suffix != ".json":
            raise InputError(f"--json: {args.json}: must end in .json")
    quiet = args.quiet

    def log(line: str) -> None:
        if not quiet:
            print(f"stitchsim: {scenario.name}: {line}", file=sys.stderr, flush=True)

    plan = plan_stitch(scenario, tol_mm=args.tol_mm, grasp=not args.no_grasp,
                       centre_insertions=args.max_insertions,
                       grasp_insertions=args.max_insertions, log=log)
    print(f"{scenario.name}: strategies tried")
    for outcome in plan.tried:
        print(f"  {outcome.line()}")
    c = plan.chosen
    load = c.result.tissue_load if c.result is not None else None
    count = f"{plan.insertions} insertion{'' if plan.insertions == 1 else 's'} in all"
    if plan.all_failed:
        print(f"chosen: none (every strategy failed), {count}")
    else:
        print(f"chosen: {c.strategy}: exit error {c.exit_error_mm:.4f} mm"
              + ("" if c.grasp_force_N is None else f", grasp force {c.grasp_force_N:.3f} N")
              + f", {count}")
    if load is not None:
        print(f"  tissue: peak displacement {load.peak_displacement_mm:.2f} mm, largest "
              f"stretch {load.max_principal_stretch:.3f}, smallest det F "
              f"{load.min_jacobian:.3f} (sub-cells "
              + ("-" if load.min_subcell_jacobian is None else f"{load.min_subcell_jacobian:.3f}")
              + f"), peak needle force {load.peak_needle_force_N:.3f} N")
        if load.folds:
            print(f"stitchsim: warning: {load.fold_message()}", file=sys.stderr)
    if args.json and c.result is not None:
        stored = Path(args.json).with_suffix(".npz")
        save_result(c.result, stored)
        write_json(args.json, {**plan.to_dict(), "result_file": stored.name})
    if not plan.met:
        print(f"stitchsim: {plan.reason}", file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------- centre-verdict
def _setup_centre_verdict(p: argparse.ArgumentParser) -> None:
    from stitchsim.studies.verdict import VERDICT_FILE

    p.add_argument("--scenarios", default="scenarios", metavar="DIR",
                   help="folder with block_10x10.toml ... block_3x10.toml (default scenarios)")
    p.add_argument("--write", metavar="OUT.json", default=str(VERDICT_FILE),
                   help="where to store the verdicts (default docs/centre_only_verdict.json"
                        ", which Table 1 reads)")
    p.add_argument("--tol-mm", type=float, default=0.05, help="tolerance (default 0.05 mm)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--quiet", action="store_true")


@command("centre-verdict", "what centre motion alone reaches on the four paper objects "
         "(the whole-stitch optimiser; minutes)", _setup_centre_verdict)
def cmd_centre_verdict(args: argparse.Namespace) -> int:
    from stitchsim.results import check_writable, write_json
    from stitchsim.studies.table1 import paper_scenarios
    from stitchsim.studies.verdict import VERDICT_INSERTIONS, centre_verdicts

    check_writable(args.write)
    scenarios = paper_scenarios(args.scenarios)
    with _bar("centre-only verdict (4 objects)", args.quiet) as bar:
        verdicts = centre_verdicts(scenarios, args.tol_mm, args.workers, progress=bar)
    for v in verdicts:
        print(f"{v.object}: {v.text()}; {v.insertions} insertions; stopped: {v.stopped}")
    write_json(args.write, {"generated_by": "stitchsim centre-verdict", "tol_mm": args.tol_mm,
                            "insertions_per_object": VERDICT_INSERTIONS,
                            "objects": [v.to_dict() for v in verdicts]})
    print(f"wrote {args.write}")
    return 0


# ---------------------------------------------------------------------- sweep
def _setup_sweep(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="sweep spec TOML file (see docs/sweep.md)")
    p.add_argument("-o", "--output", required=True, metavar="RESULTS.csv",
                   help="results CSV, one row per variant, appended as variants finish")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (local, or --dask local); default: all cores")
    p.add_argument("--dask", metavar="tcp://HOST:PORT|local",
                   help="run on a Dask cluster (scheduler address), or 'local' for a "
                        "LocalCluster on this machine")
    p.add_argument("--resume", action="store_true",
                   help="continue RESULTS.csv: skip variants already in it")
    p.add_argument("--plot", metavar="DIR", help="write exit-error and feasibility PNGs here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


@command("sweep", "run a parameter sweep (axes over a base scenario x planners) to a CSV",
         _setup_sweep)
def cmd_sweep(args: argparse.Namespace) -> int:
    from stitchsim.results import check_writable
    from stitchsim.sweep import SweepAborted, load_sweep_spec, run_sweep
    from stitchsim.sweep.table import check_new_output, read_rows

    spec = load_sweep_spec(args.spec)
    check_writable(args.output)
    check_new_output(args.output, args.resume)
    if args.dask is not None and not args.dask.strip():
        raise InputError("--dask: give a scheduler address (tcp://HOST:PORT) or 'local'")
    if args.plot:
        from stitchsim.sweep.plot import check_matplotlib

        check_matplotlib()
        if Path(args.plot).exists() and not Path(args.plot).is_dir():
            raise InputError(f"--plot: {args.plot} is not a folder")
    if spec.feasibility:
        try:
            import mink  # noqa: F401
            import mujoco  # noqa: F401
        except ImportError:
            raise InputError(f"{args.spec}: feasibility: the robot check needs mujoco and "
                             "mink (pip install stitchsim)") from None
    shape = " x ".join(str(len(a.values)) for a in spec.axes) if spec.combine == "product" \
        else f"zip of {len(spec.axes[0].values)}"
    print(f"sweep {args.spec}: {len(spec.variants)} variants ({shape} scenarios x "
          f"{len(spec.planners)} planners) on {spec.base.name}")
    try:
        with _bar("sweep", args.quiet) as bar:
            summary = run_sweep(spec, args.output, workers=args.workers, dask=args.dask,
                                resume=args.resume, progress=bar)
    except SweepAborted as exc:
        print(f"stitchsim: sweep stopped: {exc}", file=sys.stderr)
        return 1
    if summary.dropped_partial:
        print(f"  dropped a partial last line of {args.output} (that variant was run again)")
    if summary.foreign_rows:
        print(f"  {summary.foreign_rows} rows of {args.output} are not variants of this spec "
              "(kept)")
    if summary.skipped:
        print(f"  {summary.skipped} variants already in {args.output} (skipped)")
    if summary.ran:
        where = (f"{summary.workers} workers" if summary.workers else "the Dask cluster")
        print(f"  ran {summary.ran} on {where} in {summary.elapsed_s:.1f} s "
              f"({summary.rate_per_min:.1f} variants/min)")
    print(f"{summary.failed} failed, {summary.ok} ok; results in {args.output}")
    if summary.ran:
        print("  insertions ended: " + ", ".join(
            f"{summary.ends[k]} {label}" for k, label in END_LABELS.items()))
    for variant, error in summary.failures[:10]:
        values = ", ".join(f"{k}={v}" for k, v in variant.axis_values.items())
        print(f"  failed {variant.variant_id} [{variant.planner}] {values}: {error}")
    if len(summary.failures) > 10:
        print(f"  ... and {len(summary.failures) - 10} more (status = failed in the CSV)")
    if args.plot:
        from stitchsim.sweep.plot import plot_sweep

        for path in plot_sweep(spec, read_rows(args.output), args.plot):
            print(f"  wrote {path}")
    return 0


# ---------------------------------------------------------------- feasibility
def _setup_feasibility(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file (its [robot] table places the arm)")
    _plan_arguments(p)
    p.add_argument("--from-result", metavar="R.npz|R.json",
                   help="a stored insertion result (run --save-result) or a result written "
                        "as JSON (run --json, plan-stitch --json; extra keys are ignored) of "
                        "SCENARIO; a plan with a grasp is checked with both arms")
    p.add_argument("--json", metavar="OUT.json", help="the report, per waypoint")
    p.add_argument("--trajectory", metavar="OUT.csv|OUT.json", help="the joint trajectory")
    p.add_argument("--scene-out", metavar="OUT.xml",
                   help="the MJCF scene the check was made in (arm base, tissue block, needle "
                        "as built for this scenario), one self-contained file")
    add_robot_argument(p)
    p.add_argument("--quiet", action="store_true")
    # unset unless given: with --from-result they would be ignored, so they are refused
    p.set_defaults(plan=None, noise_mm=None)


#: What --from-result already fixed: the options that would contradict it.
_STORED_RESULT_FIXES = (("plan", "--plan"), ("true_tissue", "--true-tissue"),
                        ("perturb", "--perturb"), ("noise_mm", "--noise-mm"))


@command("feasibility", "can the robot arm execute the stitch? (mink IK + replay)",
         _setup_feasibility)
def cmd_feasibility(args: argparse.Namespace) -> int:
    import json
    import zipfile

    from stitchsim.planning.runner import run_plan
    from stitchsim.results import check_writable, load_result, write_json
    from stitchsim.robot.config import RobotConfig
    from stitchsim.robot.feasibility import (
        check_feasibility,
        check_result_feasibility,
        feasibility_report_lines,
        feasibility_scene,
        result_scene,
    )
    from stitchsim.robot.scene import (
        NeedleGeometry,
        TissueBlock,
        check_scenario_scene,
        write_scene_xml,
    )
    from stitchsim.robot.stitch import stitch_from_result_dict
    from stitchsim.scenario import load_scenario, physics_difference

    if args.from_result is not None:
        given = [flag for name, flag in _STORED_RESULT_FIXES if getattr(args, name) is not None]
        if given:
            raise InputError(f"--from-result and {given[0]}: the stored result is already "
                             f"simulated (its plan, tissue and noise); give one of them")
    plan = args.plan or "none"
    noise_mm = 0.0 if args.noise_mm is None else args.noise_mm
    scenario = apply_robot_argument(load_scenario(args.scenario), args.robot)
    true = _true_tissue(args, scenario)
    for out in (args.json, args.trajectory, args.scene_out):
        if out:
            check_writable(out)
    if args.trajectory and Path(args.trajectory).suffix.lower() not in (".csv", ".json"):
        raise InputError(f"--trajectory: {args.trajectory}: use a .csv or .json file")
    if args.scene_out and Path(args.scene_out).suffix.lower() != ".xml":
        raise InputError(f"--scene-out: {args.scene_out}: use a .xml file")
    config = scenario.robot or RobotConfig()
    source = args.from_result
    data = None
    if source and Path(source).is_file() and not zipfile.is_zipfile(source):
        try:
            data = json.loads(Path(source).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{source}: not a stitchsim result ({exc.__class__.__name__})"
                             ) from None
        if isinstance(data, dict) and "result_file" in data:
            data = None  # plan-stitch --json: its stored result (load_result reads it)
    if data is not None:
        stitch = stitch_from_result_dict(data, scenario, source, executed=True)
        block = TissueBlock.of(scenario.tissue)
        scene = feasibility_scene(stitch, block, config, NeedleGeometry.of(scenario.needle))
        report, trajectory = check_feasibility(stitch, block, config, scene=scene)
        plan = data.get("plan") if isinstance(data.get("plan"), str) else "stored"
        exit_error = data.get("exit_error_mm")
        scenario_name, plan_name = scenario.name, plan
    else:
        if source:
            result = load_result(source)
            differs = physics_difference(result.scenario, scenario)
            if differs is not None:
                raise InputError(f"{source}: a result of scenario {result.scenario.name!r} "
                                 f"({result.scenario.source}), not of {args.scenario}: "
                                 f"{differs}")
        else:
            # the placement and the arm file are checked before the insertion, not after
            check_scenario_scene(scenario, config, with_grasper=scenario.grasp is not None)
            with _bar(f"{scenario.name} [{plan}]", args.quiet) as bar:
                result = run_plan(scenario, plan, progress=bar, true_tissue=true,
                                  noise_mm=noise_mm)
        scene = result_scene(result, config)
        report, trajectory = check_result_feasibility(result, scene=scene)
        exit_error, scenario_name, plan_name = (result.exit_error_mm, result.scenario.name,
                                                result.plan)
    if args.json:
        write_json(args.json, {"scenario": scenario.name, "plan": plan_name,
                               "exit_error_mm": exit_error, **report.to_dict()})
    if args.trajectory:
        if args.trajectory.lower().endswith(".csv"):
            trajectory.write_csv(args.trajectory)
        else:
            trajectory.write_json(args.trajectory)
    if args.scene_out:
        write_scene_xml(scene, args.scene_out,
                        f"stitchsim feasibility scene: scenario {scenario_name}, "
                        f"plan {plan_name}.\n"
                        "Set the joints of a waypoint of the trajectory file and run "
                        "mj_kinematics:\nthe needle_centre (and grasp_centre) site is where "
                        "the check put it.")
    if not args.quiet:
        print("\n".join(feasibility_report_lines(report)))
    return 0 if report.feasible else 1


# --------------------------------------------------------------------- render
def _setup_render(p: argparse.ArgumentParser) -> None:
    from stitchsim.render.command import setup_render

    setup_render(p)


@command("render", "render a stitch off-screen: MP4 video or PNG frame (MuJoCo)", _setup_render)
def cmd_render(args: argparse.Namespace) -> int:
    from stitchsim.render.command import cmd_render as render

    return render(args)


# ----------------------------------------------------------------------- demo
def _setup_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenarios", default="scenarios", metavar="DIR")
    p.add_argument("--out", default="renders", metavar="DIR",
                   help="folder for the videos and tables, created if missing "
                        "(default renders)")
    p.add_argument("--no-video", action="store_true", help="only the table")
    p.add_argument("--quiet", action="store_true")


@command("demo", "the main job: Table 1 (four objects, planned vs unplanned) and videos",
         _setup_demo)
def cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out: cannot create the folder {out} ({exc.strerror})") from None
    args.json = str(out / "table1.json")
    args.markdown = str(out / "table1.md")
    rows = run_table1(args)
    print(f"wrote {args.json} and {args.markdown}")
    if args.no_video:
        return 0
    from stitchsim.render import import_mujoco, select_gl_backend

    select_gl_backend(None)
    import_mujoco()
    from stitchsim.render.settings import RenderSettings
    from stitchsim.render.video import render_video

    settings = RenderSettings(width=1280, height=480, frames_per_step=DEMO_FRAMES_PER_STEP)
    for r in rows:
        if r.unplanned is None or r.planned is None:
            print(f"  block_{r.object}: no video ({r.failure})")
            continue
        path = out / f"block_{r.object}.mp4"
        # on thin tissue the comparison that matters: needle only | with counter-traction
        grasp = r.countertraction.result if r.countertraction is not None else None
        thin = r.object in THIN_OBJECTS and grasp is not None
        panels = [r.planned, grasp] if thin else [r.unplanned, r.planned]
        with _bar(f"block_{r.object} video", args.quiet) as bar:
            frames = render_video(panels, path, settings, progress=bar)
        what = ("needle-only plan | counter-traction plan" if thin
                else "unplanned | planned")
        print(f"wrote {path} ({frames} frames, {what} side by side)")
    return 1 if any(r.failure for r in rows) else 0


def build_parser(commands: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or (``commands``) with the options of those only: the
    others are listed with their help line, their options (and the modules their defaults
    come from) are not built."""
    parser = _Parser(
        prog="stitchsim",
        description="Robot-assisted suturing simulator (RKPM tissue, curved needle, MuJoCo robot).",
    )
    parser.add_argument("--version", action="version", version=f"stitchsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (help_text, setup, func) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if commands is None or name in commands:
            setup(p)
        p.set_defaults(func=func)
        parser.commands[name] = p
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand; numpy floating-point warnings never reach the terminal (a run that
    diverges says so in its one error line)."""
    words = sys.argv[1:] if argv is None else argv
    # the command is the first word that is not an option (the top level has only --help
    # and --version): only its options are built
    parser = build_parser([next((w for w in words if not w.startswith("-")), "")])
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    import numpy as np

    from stitchsim.pool import sigterm_as_interrupt

    try:
        # SIGTERM is Ctrl-C: one line, no partial file (atomic writes), no child left
        with sigterm_as_interrupt(), warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            check_options(parser.commands[args.command], args)
            check_paths(args.command, args)
            return int(args.func(args) or 0)
    except InputError as exc:
        print(f"stitchsim: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f"stitchsim: did not converge: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("stitchsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
