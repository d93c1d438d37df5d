"""Benchmark: off-screen rendering speed (frames per second) of a stitch video.

Usage: python bench/render.py [--result R.npz] [--camera overview] [--frames 40]
                              [--sizes 640x480 1280x720] [--gl egl]

Rendering only: the insertion result is loaded (--result) or simulated once before any
timing (scenarios/block_3x10.toml, unplanned), and the scene, the IK and the fields are
prepared once (reported separately). Per size it reports

* render: frames per second of pose + mesh update/upload + mjr_render + overlay + readback;
* video:  the same frames piped through libx264 into an MP4 (render + encode), the rate
  ``stitchsim render`` achieves;

and the time per frame of each part of the render. Target: >= 10 fps at 640x480.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import stitchsim.render  # noqa: F401  (sets MUJOCO_GL=egl unless set, before mujoco)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--result", help="stored result (.npz); default: simulate block_3x10")
    parser.add_argument("--camera", default="overview")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--sizes", nargs="+", default=["640x480", "1280x720"])
    parser.add_argument("--gl", default=None)
    args = parser.parse_args()
    stitchsim.render.select_gl_backend(args.gl)

    import mujoco

    from stitchsim.planning.runner import run_plan
    from stitchsim.render.settings import RenderSettings, parse_size
    from stitchsim.render.timeline import Timeline
    from stitchsim.render.video import open_renderer, panels_at, prepare_views, render_video
    from stitchsim.results import load_result
    from stitchsim.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    if args.result:
        result = load_result(args.result)
    else:
        result = run_plan(load_scenario(root / "scenarios" / "block_3x10.toml"), "none")
    n_steps = len(result.steps)
    frames_per_step = max(1, round(args.frames / n_steps))
    print(f"{result.scenario.name} [{result.plan}]: {n_steps} steps; camera {args.camera}; "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}")
    for size in args.sizes:
        width, height = parse_size(size)
        settings = RenderSettings(width=width, height=height, camera=args.camera,
                                  frames_per_step=frames_per_step)
        start = time.perf_counter()
        prepared = prepare_views([result], settings)
        prepare_s = time.perf_counter() - start
        steps = Timeline(n_steps, frames_per_step).steps()[: args.frames]
        parts = dict(state=0.0, pose_mesh=0.0, upload=0.0, scene=0.0, draw=0.0, readback=0.0)
        with open_renderer(prepared, settings) as renderer:
            renderer.render(panels_at(prepared, 1.0))  # warm-up
            start = time.perf_counter()
            for step in steps:
                renderer.render(panels_at(prepared, float(step)))
            render_s = time.perf_counter() - start
            con, model, view = renderer.context, renderer.model, prepared.views[0]
            rect = mujoco.MjrRect(0, 0, width, height)
            for step in steps:
                t0 = time.perf_counter()
                panel = panels_at(prepared, float(step))[0]
                t1 = time.perf_counter()
                data = view.apply(panel.state)
                t2 = time.perf_counter()
                mujoco.mjr_uploadMesh(model, con, renderer.mesh_id)
                t3 = time.perf_counter()
                mujoco.mjv_updateScene(model, data, renderer.option, None, renderer.camera,
                                       mujoco.mjtCatBit.mjCAT_ALL.value, renderer.scene)
                view.decorate(panel.state, renderer.scene)
                t4 = time.perf_counter()
                mujoco.mjr_render(rect, renderer.scene, con)
                renderer.annotate(panel, rect)
                t5 = time.perf_counter()
                mujoco.mjr_readPixels(renderer.pixels, None, rect, con)
                t6 = time.perf_counter()
                for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5),
                                   strict=True):
                    parts[key] += dt
        with tempfile.TemporaryDirectory() as folder:
            settings_video = RenderSettings(width=width, height=height, camera=args.camera,
                                            frames_per_step=frames_per_step)
            start = time.perf_counter()
            frames = render_video([result], Path(folder) / "bench.mp4", settings_video,
                                  prepared=prepared)
            video_s = time.perf_counter() - start
        per_frame = ", ".join(f"{k} {1e3 * v / len(steps):.1f}" for k, v in parts.items())
        print(f"{size}: render {len(steps) / render_s:5.1f} fps, video (render + H.264) "
              f"{frames / video_s:5.1f} fps ({frames} frames); prepare {prepare_s:.2f} s")
        print(f"    ms per frame: {per_frame}")


if __name__ == "__main__":
    main()
