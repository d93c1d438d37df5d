"""``stitchsim run``: one insertion, optionally planned."""

from __future__ import annotations

import argparse
import sys

from stitchsim.cli.common import (
    _bar,
    _plan_arguments,
    _true_tissue,
    command,
)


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
    """Simulate one insertion; exit 0, or 1 if a plan missed its tolerance or the grasp
    force limit (``plan_failure_message``)."""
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
