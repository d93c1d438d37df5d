"""The study commands: ``calibrate``, ``table1``, ``converge``, ``table2``, ``robustness``,
``centre-verdict``, ``sweep`` and ``demo`` (the main job)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stitchsim.cli.common import (
    DEMO_FRAMES_PER_STEP,
    END_LABELS,
    THIN_OBJECTS,
    _bar,
    _Bars,
    command,
    format_ends,
    format_ends_header,
)
from stitchsim.errors import InputError
from stitchsim.package_data import SCENARIOS_DIR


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
    """Calibrate thickness_mm and write it into the --write files; exit 0."""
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


def _scenarios_argument(p: argparse.ArgumentParser) -> None:
    """``--scenarios DIR``: the paper's four objects, by default those shipped with the
    package (so the studies run from any folder)."""
    p.add_argument("--scenarios", default=str(SCENARIOS_DIR), metavar="DIR",
                   help="folder with block_10x10.toml ... block_3x10.toml (default: the paper's, "
                        "shipped with stitchsim)")


# --------------------------------------------------------------------- table1
def _setup_table1(p: argparse.ArgumentParser) -> None:
    from stitchsim.studies.convergence import REFINEMENTS

    _scenarios_argument(p)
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
    """Compute and print Table 1, write --json and --markdown; returns the rows (``Table1Row``)."""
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
    """Table 1; exit 0, or 1 if an unplanned or planned run failed."""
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
                   help="what each level halves: all (the spacings and the step, default), "
                        "spacings, background, needle-zone, track (the needle zone but for "
                        "3 mm before the entry) or path (track and the step)")
    p.add_argument("--json", metavar="OUT.json", help="write the study as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress")


@command("converge", "is the exit error converged? the scenario at successively halved "
         "spacings and step", _setup_converge)
def cmd_converge(args: argparse.Namespace) -> int:
    """The convergence study; exit 0 if the exit error converged, else 1."""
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
    print(f"  {'level':>5}  {'spacing':>8}  {'needle':>7}  {'track':>7}  {'step':>6}  "
          f"{'particles':>9}  {'exit error':>10}  {'depth':>6}  {'entry u':>7}  {'time':>7}")
    for lv in study.levels:
        value = "failed" if lv.exit_error_mm is None else f"{lv.exit_error_mm:.4f}"
        depth = "" if lv.track_depth_mm is None else f"{lv.track_depth_mm:.2f}"
        entry = "" if lv.entry_displacement_mm is None else f"{lv.entry_displacement_mm:.3f}"
        print(f"  {lv.level:>5}  {lv.spacing_mm:>8.4g}  {lv.needle_spacing_mm:>7.4g}  "
              f"{lv.track_spacing_mm:>7.4g}  {lv.step_rad:>6.4g}  {lv.particles:>9}  "
              f"{value:>10}  {depth:>6}  {entry:>7}  {lv.wall_time_s:>6.1f}s")
    if study.order is not None:
        print(f"  observed order {study.order:.2f}, Richardson estimate "
              f"{study.estimate_mm:.4f} mm")
    if study.default_error_mm is not None:
        print(f"  resolution error of level 0: {study.default_error_mm:.4f} mm")
    if study.plan_on_finer_mm is not None:
        finer = study.levels[1]
        print(f"  the level-0 plan executed on the model at spacing {finer.spacing_mm:g} / "
              f"{finer.needle_spacing_mm:g} / {finer.track_spacing_mm:g} mm: "
              f"{study.plan_on_finer_mm:.4f} mm")
    print(study.verdict())
    if args.json:
        write_json(args.json, study.to_dict())
    return 0 if study.converged else 1


def _stderr(bars: _Bars, line: str) -> None:
    """A result line on stderr below the progress bar (progress stays off stdout)."""
    bars.close()
    print(line, file=sys.stderr, flush=True)


# --------------------------------------------------------------------- table2
def _refine_argument(p: argparse.ArgumentParser) -> None:
    """``--refine NAME``: the study again on the next finer model, each figure +- its
    difference there."""
    from stitchsim.resolution import REFINEMENTS

    p.add_argument("--refine", default=None, choices=REFINEMENTS,
                   help="also the same study on the next finer model (spacings: both "
                        "particle spacings halved), each figure shown +- its difference "
                        "there")


def _finer(scenario, refine: str | None):
    """The next finer model of ``refine`` (checked before any work), or None."""
    if refine is None:
        return None
    from stitchsim.resolution import refined

    try:
        return refined(scenario, 1, refine)
    except InputError as exc:
        raise InputError(f"--refine {refine}: the finer model is not valid: {exc}") from None


def _setup_table2(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", default=str(SCENARIOS_DIR / "block_10x10.toml"),
                   help="nominal scenario (default: the paper's block_10x10.toml, shipped "
                        "with stitchsim)")
    p.add_argument("--errors", default="0.3,0.45,0.6,0.8",
                   help="stiffness errors s of the true tissue, comma-separated (each > -1)")
    _refine_argument(p)
    p.add_argument("--json", metavar="OUT.json")


@command("table2", "the shape of the paper's Table 2: open-loop reduction vs model error",
         _setup_table2)
def cmd_table2(args: argparse.Namespace) -> int:
    """The mismatch scan of Table 2's shape (with --refine, again on the finer model);
    exit 0."""
    from stitchsim.resolution import resolution_label
    from stitchsim.results import check_writable, write_json
    from stitchsim.scenario import load_scenario
    from stitchsim.studies.table2 import (
        PAPER_TABLE2_MM,
        count_row_ends,
        format_resolution_row,
        mismatch_scan,
        parse_errors,
        resolution_errors,
    )

    errors = parse_errors(args.errors)
    scenario = load_scenario(args.scenario)
    finer_scenario = _finer(scenario, args.refine)
    if args.json:
        check_writable(args.json)
    rows = mismatch_scan(scenario, errors)
    data = {"scenario": scenario.name, "paper_table2_mm": PAPER_TABLE2_MM,
            "rows": [r.to_dict() for r in rows], "ends": count_row_ends(rows)}
    if finer_scenario is not None:
        print(f"the same on the finer model ({resolution_label(finer_scenario)}):")
        finer = mismatch_scan(finer_scenario, errors)
        res = resolution_errors(rows, finer)
        print("exit error \u00b1 the difference to the finer model:")
        for row, e in zip(rows, res, strict=True):
            print(format_resolution_row(row, e))
        data["refine"] = args.refine
        data["rows"] = [r.to_dict() | e for r, e in zip(rows, res, strict=True)]
        data["finer"] = {"rows": [r.to_dict() for r in finer], "ends": count_row_ends(finer)}
    if args.json:
        write_json(args.json, data)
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
    _refine_argument(p)
    p.add_argument("--quiet", action="store_true")


@command("robustness", "exit errors of none / open-loop / closed-loop on wrong tissue models",
         _setup_robustness)
def cmd_robustness(args: argparse.Namespace) -> int:
    """The robustness study, printed per strategy; exit 0."""
    from stitchsim.resolution import resolution_label
    from stitchsim.results import check_writable, write_json
    from stitchsim.scenario import load_scenario
    from stitchsim.studies.robustness import (
        plot_robustness,
        resolution_errors,
        robustness,
        sample_perturbations,
    )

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
    finer_scenario = _finer(scenario, args.refine)
    with _bar(f"{scenario.name} robustness", args.quiet) as bar:
        study = robustness(scenario, args.samples, args.spread, args.seed, args.noise_mm,
                           args.workers, progress=bar, grasp=grasp)
    finer = errors = None
    if finer_scenario is not None:
        with _bar(f"{scenario.name} robustness, finer model", args.quiet) as bar:
            finer = robustness(finer_scenario, args.samples, args.spread, args.seed,
                               args.noise_mm, args.workers, progress=bar, grasp=grasp)
        errors = resolution_errors(study, finer)
    print(f"{scenario.name}: {args.samples} true tissues, parameters off by up to "
          f"+-{100 * args.spread:.0f} % (nominal plan {study.nominal_plan_error_mm:.4f} mm)")
    if study.grasp is not None:
        print(f"  open-loop and closed-loop with counter-traction: forceps at "
              f"{study.grasp.position_mm:.2f} mm (none: the needle alone)")
    if study.nominal_plan_over_limit:
        print(f"  the nominal plan does not meet its limits: {study.nominal_plan_over_limit}")
    _print_robustness(study, errors)
    if finer is not None:
        print(f"the same on the finer model ({resolution_label(finer_scenario)}; nominal plan "
              f"{finer.nominal_plan_error_mm:.4f} mm):")
        _print_robustness(finer, None)
    if args.json:
        data = study.to_dict()
        if finer is not None:
            data["refine"] = args.refine
            for name, e in errors.items():
                data["summary"][name].update(e)
            data["finer"] = finer.to_dict()
        write_json(args.json, data)
    if args.plot:
        plot_robustness(study, args.plot)
    return 0


def _print_robustness(study, errors: dict | None) -> None:
    """The strategies' median / 90th / worst (mm), each +- its resolution error where
    ``errors`` (``robustness.resolution_errors``) is given ("+- ?" where the two models'
    statistics are not over the same true tissues), and their ends."""
    from stitchsim.studies.robustness import STATISTICS

    width = 9 if errors is None else 18
    print(f"{'strategy':>12} | {'median mm':>{width}} {'90th mm':>{width}} "
          f"{'worst mm':>{width}} | {format_ends_header()}")
    for name, s in study.summary().items():
        cells = []
        for stat in STATISTICS:
            if not s["runs"]:
                cells.append(f"{'-':>{width}}")
                continue
            text = f"{s[stat]:.4f}"
            if errors is not None:
                e = errors[name][f"{stat.removesuffix('_mm')}_resolution_error_mm"]
                text += f" \u00b1 {'?' if e is None else f'{e:.4f}'}"
            cells.append(f"{text:>{width}}")
        print(f"{name:>12} | {' '.join(cells)} | {format_ends(s['ends'])}")
        if errors is not None and errors[name]["paired_runs"]:
            e = errors[name]
            print(f"{'':>12}   each true tissue's own exit error moves by "
                  f"{e['sample_resolution_error_median_mm']:.4f} mm (median), at most "
                  f"{e['sample_resolution_error_max_mm']:.4f} mm, over the "
                  f"{e['paired_runs']} that count on both models")
        if s["over_force_limit"]:
            print(f"{'':>12}   {s['over_force_limit']} runs over the grasp force limit "
                  f"{study.grasp.force_limit_N:g} N")


# ------------------------------------------------------------- centre-verdict
def _setup_centre_verdict(p: argparse.ArgumentParser) -> None:
    from stitchsim.studies.verdict import VERDICT_FILE

    _scenarios_argument(p)
    p.add_argument("--write", metavar="OUT.json", default=str(VERDICT_FILE),
                   help="where to store the verdicts (default docs/centre_only_verdict.json"
                        ", which Table 1 reads)")
    p.add_argument("--tol-mm", type=float, default=0.05, help="tolerance (default 0.05 mm)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--quiet", action="store_true")


@command("centre-verdict", "what centre motion alone reaches on the four paper objects "
         "(the whole-stitch optimiser; minutes)", _setup_centre_verdict)
def cmd_centre_verdict(args: argparse.Namespace) -> int:
    """Compute and write the centre-only verdicts; exit 0."""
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
    """Run a sweep to its CSV (and plots); exit 0, or 1 if the backend broke."""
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


# ----------------------------------------------------------------------- demo
def _setup_demo(p: argparse.ArgumentParser) -> None:
    _scenarios_argument(p)
    p.add_argument("--out", default="renders", metavar="DIR",
                   help="folder for the videos and tables, created if missing "
                        "(default renders)")
    p.add_argument("--no-video", action="store_true", help="only the table")
    p.add_argument("--quiet", action="store_true")


@command("demo", "the main job: Table 1 (four objects, planned vs unplanned) and videos",
         _setup_demo)
def cmd_demo(args: argparse.Namespace) -> int:
    """Table 1 and its videos in --out; exit 0, or 1 if a Table 1 run failed."""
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
