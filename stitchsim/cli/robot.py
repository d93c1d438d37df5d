"""The robot commands: ``feasibility`` (mink IK and the dynamic replay) and ``render``."""

from __future__ import annotations

import argparse
from pathlib import Path

from stitchsim.cli.common import (
    _bar,
    _plan_arguments,
    _true_tissue,
    command,
)
from stitchsim.errors import InputError
from stitchsim.robot.arm_option import add_robot_argument, apply_robot_argument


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
    """Check the stitch on the robot arm; exit 0 if feasible, 1 if not."""
    from stitchsim.results import check_writable, write_json
    from stitchsim.robot.check import check_plan, check_stored
    from stitchsim.robot.feasibility import feasibility_report_lines
    from stitchsim.robot.scene import write_scene_xml
    from stitchsim.scenario import load_scenario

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
    if args.from_result:
        check = check_stored(scenario, args.from_result)
    else:
        with _bar(f"{scenario.name} [{plan}]", args.quiet) as bar:
            check = check_plan(scenario, plan, true_tissue=true, noise_mm=noise_mm,
                               progress=bar)
    report = check.report
    if args.json:
        write_json(args.json, {"scenario": scenario.name, "plan": check.plan,
                               "exit_error_mm": check.exit_error_mm, **report.to_dict()})
    if args.trajectory:
        if args.trajectory.lower().endswith(".csv"):
            check.trajectory.write_csv(args.trajectory)
        else:
            check.trajectory.write_json(args.trajectory)
    if args.scene_out:
        write_scene_xml(check.scene, args.scene_out,
                        f"stitchsim feasibility scene: scenario {check.scenario_name}, "
                        f"plan {check.plan}.\n"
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
    """Render a stitch (``stitchsim.render.command.cmd_render``, whose exit code it returns)."""
    from stitchsim.render.command import cmd_render as render

    return render(args)
