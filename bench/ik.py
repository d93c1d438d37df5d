"""Benchmark: IK time of a whole synthetic stitch and iterations per waypoint.

Usage: python bench/ik.py [--height-mm 30] [--repeats 5] [--waypoints-per-step 5]

The synthetic stitch turns the tip from 0 to -pi in ~0.08 rad steps about a centre on the
top surface at x = 25 mm (39 steps, 196 waypoints at 5 per step). The scene is compiled
once; each repeat solves the whole stitch from the home posture. Target: <= 0.5 s.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stitchsim.robot.ik import IkSettings, solve_stitch_ik
from stitchsim.robot.scene import build_scene
from stitchsim.robot.scene_common import TissueBlock
from stitchsim.robot.stitch import synthetic_stitch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height-mm", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--waypoints-per-step", type=int, default=5)
    args = parser.parse_args()

    settings = IkSettings(waypoints_per_step=args.waypoints_per_step)
    scene = build_scene(TissueBlock(100.0, args.height_mm, 40.0))
    stitch = synthetic_stitch(args.height_mm)
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        trajectory = solve_stitch_ik(scene, stitch, settings)
        times.append(time.perf_counter() - start)
    iterations = trajectory.ik_iterations
    print(
        f"block 100 x {args.height_mm:g} x 40 mm, {stitch.n_steps} insertion steps, "
        f"{len(trajectory)} waypoints ({args.waypoints_per_step} per step)"
    )
    print(
        f"IK time per stitch: best {min(times):.3f} s, median {np.median(times):.3f} s "
        f"over {args.repeats} runs (target <= 0.5 s)"
    )
    print(
        f"iterations: first waypoint (from home) {iterations[0]}, then "
        f"mean {iterations[1:].mean():.2f}, max {iterations[1:].max()}, "
        f"total {iterations.sum()}"
    )
    counts = np.bincount(iterations[1:])
    print(
        "iterations per warm-started waypoint: "
        + ", ".join(f"{n}: {c}" for n, c in enumerate(counts) if c)
    )
    print(
        f"worst IK error: {trajectory.position_error_m.max() * 1e3:.4f} mm, "
        f"{trajectory.orientation_error_rad.max() * 1e3:.4f} mrad; "
        f"all converged: {bool(trajectory.converged.all())}"
    )
    print("per-waypoint iterations:", " ".join(str(int(i)) for i in iterations))


if __name__ == "__main__":
    main()
