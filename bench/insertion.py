"""Benchmark: the 10x10 unplanned insertion at the default spacing, where the time goes.

Prints the wall time split into assembly, linear solves (factor + solve, PARDISO or
SuperLU), Levenberg-Marquardt (new tip points) and the rest, and the Newton iterations per
step. Target: <= 10 s on the 2-core machine.

    python bench/insertion.py [SCENARIO.toml] [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    sys.path.insert(0, str(ROOT))
    from stitchsim.insertion import simulate
    from stitchsim.rkpm.linalg import default_backend
    from stitchsim.scenario import load_scenario

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/block_10x10.toml"))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    runs = []
    for _ in range(args.repeat):
        r = simulate(scenario)
        runs.append(r)
    best = min(runs, key=lambda r: r.wall_time_s)
    particles = best.displacement_field.particles
    print(f"{scenario.name}: {len(particles)} particles, "
          f"solver {default_backend()}, {len(best.steps)} steps, exit error "
          f"{best.exit_error_mm:.4f} mm")
    walls = [r.wall_time_s for r in runs]
    print(f"wall time: median {statistics.median(walls):.2f} s, min {min(walls):.2f} s over "
          f"{len(walls)} runs (target <= 10 s)")
    print("split of the fastest run:")
    for key in ("assembly", "linear_solve", "lm", "other"):
        value = best.timing_s[key]
        print(f"  {key:>12}: {value:6.2f} s ({100 * value / best.wall_time_s:4.1f} %)")
    its = [s.newton_iterations for s in best.steps]
    print(f"Newton iterations per step: mean {statistics.mean(its):.2f}, max {max(its)}, "
          f"total {sum(its)}")


if __name__ == "__main__":
    main()
