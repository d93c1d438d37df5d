"""The ``stitchsim render`` subcommand: argument checks first, then physics, then frames.

    stitchsim render SCENARIO.toml -o OUT.mp4|OUT.png [--plan none|...]
        [--from-result R.npz ...] [--camera closeup|overview] [--size WxH] [--fps N]
        [--frames-per-step N] [--side-by-side] [--magnify K] [--step N] [--gl egl|osmesa]

Every bad argument (size, camera, output suffix or folder, step out of range, a stored result
of another scenario, a backend without an OpenGL context) is one ``InputError`` line on
stderr and exit code 2, raised before any simulation or rendering, and no file is left.
``--step`` can only be checked against the result's step count once the result exists: from
``--from-result`` that is immediate, otherwise right after the simulation, still before any
rendering.

A scenario with a ``[grasp]`` (counter-traction) is rendered with both arms, the forceps
closed on the tissue at the grasp and the grasp force in the overlay; with
``--side-by-side`` the left panel is the needle-only plan (the same ``--plan`` on the
scenario without its grasp) and the right one the counter-traction plan. A stored result
with a grasp (``path.grasp``) goes to the counter-traction panel, one without to the other.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

from stitchsim.errors import InputError

OUTPUT_SUFFIXES = (".mp4", ".png")
SIDE_BY_SIDE_SIZE = "1280x480"
"""Default --size with --side-by-side (each panel 640 x 480)."""


def setup_render(p: argparse.ArgumentParser) -> None:
    """Arguments of ``stitchsim render``.

    Args:
        p: the subcommand's parser, to add the arguments to.
    """
    from stitchsim.planning.names import PLANS
    from stitchsim.render import GL_BACKENDS
    from stitchsim.render.settings import CAMERAS, RenderSettings

    d = RenderSettings()
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("-o", "--output", required=True, metavar="OUT.mp4|OUT.png",
                   help="video (H.264 MP4) or one frame (PNG)")
    p.add_argument("--plan", default=None, choices=PLANS,
                   help="path planner (default none; with --from-result: the stored plans)")
    p.add_argument("--from-result", action="append", default=[], metavar="R.npz|P.json",
                   help="use a stored result (stitchsim run --save-result, or a plan-stitch "
                        "--json file) instead of simulating; repeat for --side-by-side (one "
                        "per plan)")
    p.add_argument("--camera", default=d.camera, help=f"{' | '.join(CAMERAS)} "
                   f"(default {d.camera}: along the needle axis at the bite)")
    p.add_argument("--size", default=None, metavar="WxH",
                   help=f"whole frame size in pixels, both even (default {d.width}x{d.height}; "
                        f"side by side {SIDE_BY_SIDE_SIZE}: two {d.width}x{d.height} panels)")
    p.add_argument("--fps", type=int, default=d.fps, help=f"video frame rate (default {d.fps})")
    p.add_argument("--frames-per-step", type=int, default=d.frames_per_step, metavar="N",
                   help=f"video frames per insertion step (default {d.frames_per_step}); the "
                        "video has steps x N frames")
    p.add_argument("--side-by-side", action="store_true",
                   help="unplanned (left) and --plan (right) in one video")
    p.add_argument("--magnify", type=float, default=d.magnify, metavar="K",
                   help="draw the deformation K times larger (default 1, true scale)")
    p.add_argument("--step", type=int, default=None, metavar="N",
                   help="PNG only: the insertion step to draw (0 = start; default the last)")
    p.add_argument("--gl", default=None, choices=GL_BACKENDS,
                   help="off-screen OpenGL backend (default: MUJOCO_GL, else egl)")
    p.add_argument("--shadows", action="store_true",
                   help="shadows and reflections (slow with a software renderer)")
    p.add_argument("--no-antialias", action="store_true",
                   help="no multisampling (about 2x faster with a software renderer)")
    p.add_argument("--no-inset", action="store_true",
                   help="overview camera: no close-up inset")
    from stitchsim.robot.arm_option import add_robot_argument

    add_robot_argument(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def _checked_output(path_text: str) -> Path:
    from stitchsim.results import check_writable

    path = Path(path_text)
    if path.suffix.lower() not in OUTPUT_SUFFIXES:
        raise InputError(f"{path}: output must end in {' or '.join(OUTPUT_SUFFIXES)}, "
                         f"got {path.suffix or 'no suffix'!r}")
    return check_writable(path)


def _plans(args: argparse.Namespace, with_grasp: bool = False) -> list[tuple[str, bool]]:
    """The panels as (plan, with the scenario's grasp) pairs, left to right."""
    if not args.side_by_side:
        return [(args.plan, with_grasp)]
    if with_grasp:
        return [(args.plan, False), (args.plan, True)]
    if args.plan == "none":
        raise InputError("--side-by-side: give --plan other than 'none' (the right panel)")
    return [("none", False), (args.plan, False)]


def _label(panel: tuple[str, bool]) -> str:
    return f"{panel[0]!r}" + (" with the grasp" if panel[1] else "")


def cmd_render(args: argparse.Namespace) -> int:
    """Check everything cheap, load or simulate the results, render, report.

    Args:
        args: the parsed arguments of ``setup_render``.

    Returns:
        The exit status, 0.

    Raises:
        InputError: a bad argument, a stored result of another scenario or plan, a bad arm
            placement, or no off-screen OpenGL context (before any simulation).
        ConvergenceError: a simulation found no equilibrium.
    """
    from stitchsim.render import import_mujoco, select_gl_backend

    select_gl_backend(args.gl)
    import_mujoco()
    from stitchsim.render.settings import RenderSettings, parse_size

    size = args.size or (SIDE_BY_SIDE_SIZE if args.side_by_side
                         else f"{RenderSettings.width}x{RenderSettings.height}")
    width, height = parse_size(size)
    settings = RenderSettings(width=width, height=height, camera=args.camera, fps=args.fps,
                              frames_per_step=args.frames_per_step, magnify=args.magnify,
                              shadows=args.shadows, antialias=not args.no_antialias,
                              inset=not args.no_inset)
    output = _checked_output(args.output)
    is_png = output.suffix.lower() == ".png"
    if args.step is not None and not is_png:
        raise InputError("--step: only for a PNG output (a video shows every step)")
    if args.step is not None and args.step < 0:
        raise InputError(f"--step: must be >= 0, got {args.step}")

    from stitchsim.planning.runner import run_plan
    from stitchsim.progress import ProgressBar
    from stitchsim.render.renderer import check_gl_context
    from stitchsim.results import load_result
    from stitchsim.robot.arm_option import apply_robot_argument
    from stitchsim.scenario import load_scenario

    scenario = apply_robot_argument(load_scenario(args.scenario), args.robot)
    loaded = [(path, load_result(path)) for path in args.from_result]
    if args.robot is not None:  # the stored plans, shown on the arm asked for
        loaded = [(path, dataclasses.replace(
            result, scenario=apply_robot_argument(result.scenario, args.robot)))
            for path, result in loaded]
    # a stored plan with a grasp (plan-stitch) brings its grasp: the scenario need not say it
    with_grasp = scenario.grasp is not None or any(r.path.grasp is not None for _, r in loaded)
    if args.plan is None and loaded:  # the panels are the stored results, in their order
        plans = [(r.plan, r.path.grasp is not None) for _, r in loaded]
        if args.side_by_side and len(plans) != 2:
            raise InputError("--side-by-side: give --plan other than 'none', or two stored "
                             f"results (--from-result) for the two panels, got {len(plans)}")
        if not args.side_by_side and len(plans) != 1:
            raise InputError(f"--from-result: one stored result without --side-by-side, got "
                             f"{len(plans)}")
    else:
        args.plan = args.plan or "none"
        plans = _plans(args, with_grasp)
    needle_only = scenario.replace(grasp=None) if scenario.grasp is not None else scenario
    if args.step is not None:
        limit = 2 * math.ceil(math.pi / scenario.needle.step_rad) + 5  # the simulation's cap
        if args.step > limit:
            raise InputError(f"--step: must be in [0, N] with N <= {limit} for this "
                             f"scenario, got {args.step}")
    stored: dict[tuple[str, bool], object] = {}
    for path, result in loaded:
        key = (result.plan, result.path.grasp is not None)
        # the tissue, needle and bite must be the scenario's; the grasp is the plan's
        if result.scenario.replace(grasp=None).to_dict() != needle_only.to_dict():
            raise InputError(f"{path}: stored for scenario {result.scenario.name!r} "
                             f"({result.scenario.source}), not {args.scenario}")
        if key not in plans:
            raise InputError(f"{path}: a result of plan {_label(key)}; this render needs "
                             f"{' and '.join(_label(p) for p in plans)}")
        if key in stored:
            raise InputError(f"{path}: a second stored result of plan {_label(key)}")
        stored[key] = result
    if args.step is not None:
        for result in stored.values():
            if args.step > len(result.steps):
                raise InputError(f"--step: must be in [0, {len(result.steps)}] (the stored "
                                 f"result has {len(result.steps)} steps), got {args.step}")
    check_gl_context()
    from stitchsim.robot.scene import check_scenario_scene

    # the arms' placement and arm file before any simulation (the views build the scene)
    check_scenario_scene(scenario, with_grasper=any(grasp for _, grasp in plans))

    show = None if not args.quiet else False
    results = []
    for plan, grasp in plans:
        if (plan, grasp) not in stored:
            label = f"{scenario.name} [{plan}{' + grasp' if grasp else ''}] simulate"
            with ProgressBar(label, enabled=show) as bar:
                stored[(plan, grasp)] = run_plan(scenario if grasp else needle_only, plan,
                                                 progress=bar)
        results.append(stored[(plan, grasp)])

    from stitchsim.render.video import check_step, prepare_views, render_png, render_video

    prepared = prepare_views(results, settings)
    if is_png:
        step = prepared.n_steps if args.step is None else args.step
        check_step(prepared, step)
        render_png(results, output, settings, step, prepared=prepared)
        summary = f"step {step} of {prepared.n_steps}"
    else:
        with ProgressBar(f"{scenario.name} render", enabled=show) as bar:
            frames = render_video(results, output, settings, progress=bar, prepared=prepared)
        summary = (f"{frames} frames = {prepared.n_steps} steps x {settings.frames_per_step}, "
                   f"{settings.fps} fps")
    if not args.quiet:
        print(f"wrote {output} ({settings.width}x{settings.height}, camera {settings.camera}, "
              f"{summary})")
    return 0
