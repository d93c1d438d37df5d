"""``stitchsim plan-stitch``: where the needle must go, and whether forceps are needed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stitchsim.cli.common import (
    command,
)
from stitchsim.errors import InputError


# ---------------------------------------------------------------- plan-stitch
def _setup_plan_stitch(p: argparse.ArgumentParser) -> None:
    from stitchsim.planning.names import STITCH_TOL_MM as DEFAULT_TOL_MM
    from stitchsim.resolution import REFINEMENTS

    p.add_argument("scenario", help="scenario TOML file (with [grasp]: that grasp only)")
    p.add_argument("--no-grasp", action="store_true",
                   help="centre motion only (no second instrument)")
    p.add_argument("--tol-mm", type=float, default=DEFAULT_TOL_MM,
                   help=f"exit error to reach (default {DEFAULT_TOL_MM} mm)")
    p.add_argument("--max-insertions", type=int, default=20,
                   help="insertions the whole-stitch optimiser may use per strategy "
                        "(default 20; 0: aim rule only)")
    p.add_argument("--check", default="track", choices=(*REFINEMENTS, "none"),
                   help="execute a plan that meets --tol-mm on the next finer model too, "
                        "at its own step, and count it as met only if it meets the "
                        "tolerance there: a refinement of 'converge --refine' (default "
                        "track: the needle's path; none: no check)")
    p.add_argument("--json", metavar="OUT.json",
                   help="the chosen plan (strategy, exit_error_mm, grasp, needle and grasp "
                        "poses, every strategy tried); its insertion is stored beside it "
                        "as OUT.npz, which feasibility/render --from-result OUT.json read")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


@command("plan-stitch", "where must the needle go, and is a second instrument needed?",
         _setup_plan_stitch)
def cmd_plan_stitch(args: argparse.Namespace) -> int:
    """Plan the stitch (``plan_stitch``); exit 0 if the chosen plan meets --tol-mm, else 1."""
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
                       grasp_insertions=args.max_insertions,
                       check=None if args.check == "none" else args.check, log=log)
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
              + ("" if c.on_finer_mm is None
                 else f" ({c.on_finer_mm:.4f} mm on the finer model)")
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
