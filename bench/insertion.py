"""Benchmark: one insertion (default the 10x10 unplanned one), where the time goes.

Prints the median wall time over ``--repeat`` runs and the split of the median run:
setup (the tissue model), assembly (residuals, cell moduli, assembled tangents),
factorisation, solves (triangular solves), matvec (the matrix-free tangent products of
GMRES), tip search (Levenberg-Marquardt, eq. 10) and the rest; Newton iterations,
factorisations and GMRES iterations per step. Targets (issue 13, 2 cores): 10x10
unplanned <= 2.0 s, the 3x10 open-loop plan <= 6 s, half the spacing <= 4x the time.

``--baseline`` runs the same scenario with the old solver settings (a factorisation at
every Newton iteration: ``[solver] linear_solver = "direct"``) in the same process,
alternating with the new ones, and prints the ratio of the medians; both hold the track at
points (``needle.track_hold = "point"``), which the direct path needs. ``--against DIR``
does the same with another checkout of stitchsim (e.g. ``git worktree add /tmp/old
HEAD~5``), each of its runs in a subprocess: the old code, not only its settings.
Each run builds the tissue model anew; ``--warm`` reuses it after the first (the
process's model cache, as a planner's or a study's later insertions do). ``--memory`` adds
one run under ``tracemalloc``: its peak, and the traced memory after
each step against the results stored so far (what a step may keep).

    python bench/insertion.py [SCENARIO.toml] [--plan none|open-loop] [--repeat N]
        [--baseline] [--against DIR [--against-env KEY=VALUE]] [--spacing MM] [--memory]
        [--warm] [--threads N]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("setup", "assembly", "factorization", "solve", "matvec", "lm", "other")

_CHILD = """
import dataclasses, json, sys
from stitchsim.insertion import simulate
from stitchsim.scenario import load_scenario
sc = load_scenario(sys.argv[1])
spacing = float(sys.argv[3])
if spacing > 0:
    t = sc.tissue
    sc = dataclasses.replace(sc, tissue=dataclasses.replace(t, spacing_mm=spacing))
planner = None
if sys.argv[2] == "open-loop":
    from stitchsim.planning.planners import OpenLoopPlanner
    planner = OpenLoopPlanner()
r = simulate(sc, planner)
print(json.dumps({"wall": r.wall_time_s, "exit_error_mm": r.exit_error_mm,
                  "timing": r.timing_s,
                  "newton": sum(s.newton_iterations for s in r.steps),
                  "steps": len(r.steps)}))
"""


@dataclasses.dataclass
class Run:
    wall: float
    exit_error_mm: float
    timing: dict[str, float]
    newton: int
    steps: int
    factorizations: int = -1
    gmres: int = -1
    solves: int = 0  # Newton steps solved by GMRES (planner trials included)
    particles: int = 0


def _scenario(path: str, spacing: float | None):
    from stitchsim.scenario import load_scenario

    sc = load_scenario(path)
    if spacing:
        # the background spacing only: the needle zone stays at needle_spacing_mm, tied to
        # the track's point spacing (see tests/test_insertion.py, halving h)
        sc = dataclasses.replace(sc, tissue=dataclasses.replace(sc.tissue, spacing_mm=spacing))
    return sc


def _planner(name: str):
    """None (unplanned) or the open-loop planner (``stitchsim run --plan open-loop``)."""
    if name == "none":
        return None
    from stitchsim.planning.planners import OpenLoopPlanner

    return OpenLoopPlanner()


def run_here(scenario, plan: str, progress=None, warm: bool = False) -> Run:
    """One insertion in this process; counts from the tissue's solver. The tissue model is
    built anew (``warm``: taken from the process's cache where an earlier run built it, as
    the later insertions of a planner or a study do)."""
    import stitchsim.insertion.loop as loop
    from stitchsim.insertion.problem import clear_tissue_models

    if not warm:
        clear_tissue_models()

    seen = {}

    class Counted(loop.NeedleTissue):
        def __init__(self, *args):
            super().__init__(*args)
            seen["tissue"] = self

    original = loop.NeedleTissue
    loop.NeedleTissue = Counted
    try:
        r = loop.simulate(scenario, _planner(plan), progress=progress)
    finally:
        loop.NeedleTissue = original
    solver = seen["tissue"].solver
    return Run(r.wall_time_s, r.exit_error_mm, dict(r.timing_s),
               sum(s.newton_iterations for s in r.steps), len(r.steps),
               solver.factorizations, solver.krylov_iterations, solver.krylov_solves,
               len(r.displacement_field.particles))


def run_other(checkout: str, scenario_path: str, plan: str, spacing: float | None,
              env: dict[str, str] | None = None) -> Run:
    """One insertion with the stitchsim of another checkout, in a subprocess (``env``:
    more environment variables, e.g. OPENBLAS_NUM_THREADS=1)."""
    out = subprocess.run([sys.executable, "-c", _CHILD, str(Path(scenario_path).resolve()),
                          plan, str(spacing or 0.0)],
                         env={"PYTHONPATH": checkout, "PATH": "", **(env or {})},
                         cwd=checkout, capture_output=True, text=True, check=True)
    d = json.loads(out.stdout.strip().splitlines()[-1])
    return Run(d["wall"], d["exit_error_mm"], d["timing"], d["newton"], d["steps"])


def report(name: str, runs: list[Run]) -> float:
    walls = [r.wall for r in runs]
    median = statistics.median(walls)
    mid = min(runs, key=lambda r: abs(r.wall - median))
    print(f"{name}: median {median:.2f} s (min {min(walls):.2f}, max {max(walls):.2f}) over "
          f"{len(runs)} runs; exit error {mid.exit_error_mm:.10f} mm")
    split = ", ".join(f"{k} {mid.timing[k]:.2f}" for k in KEYS if k in mid.timing)
    rest = sorted(set(mid.timing) - set(KEYS))
    split += "".join(f", {k} {mid.timing[k]:.2f}" for k in rest)
    print(f"  split of the median run (s): {split}")
    line = f"  per step: Newton iterations {mid.newton / mid.steps:.2f} ({mid.newton} in " \
           f"{mid.steps} steps)"
    if mid.factorizations >= 0:
        line += f", factorisations {mid.factorizations / mid.steps:.2f} ({mid.factorizations})"
        if mid.solves:
            line += (f", GMRES iterations {mid.gmres / mid.solves:.2f} per Newton step "
                     f"({mid.gmres} in {mid.solves} steps, planner trials included)")
    print(line)
    return median


def memory(scenario, plan: str) -> None:
    """Peak traced memory of one insertion, and the traced memory after each step against
    the bytes of the results stored so far (the d_free history)."""
    samples: list[tuple[int, int]] = []

    def progress(done, total, message):
        samples.append((done, tracemalloc.get_traced_memory()[0]))

    tracemalloc.start()
    tracemalloc.reset_peak()
    r = run_here(scenario, plan, progress)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    per_step = 2 * 8 * (r.particles)  # one (N, 2) float history array, bound above
    print(f"memory: peak {peak / 2**20:.1f} MiB traced (NumPy and Python; MKL's PARDISO "
          f"memory is its own, below)")
    if len(samples) >= 4:
        steps = [s for s, _ in samples]
        mem = [m for _, m in samples]
        half = len(samples) // 2
        slope = (statistics.mean(mem[half:]) - statistics.mean(mem[:half])) / max(
            statistics.mean(steps[half:]) - statistics.mean(steps[:half]), 1e-9)
        print(f"  after each step: {mem[0] / 2**20:.1f} -> {mem[-1] / 2**20:.1f} MiB over "
              f"{steps[-1]} steps, {slope / 2**10:.0f} KiB per step (the stored history: "
              f"<= {per_step / 2**10:.0f} KiB per step)")


def pardiso_memory(scenario) -> None:
    from stitchsim.insertion.problem import NeedleTissue

    tissue = NeedleTissue(scenario)
    solver = tissue.solver
    if solver.backend != "pardiso":
        return
    state = tissue.initial_state()
    d_full = tissue.disc.expand(state.d_free)
    solver.factorize(tissue.disc.assemble(d_full).stiffness)
    iparm = solver._pardiso.iparm
    print(f"  PARDISO: analysis {iparm[14] / 2**10:.1f} MiB, factorisation and solve "
          f"{(iparm[15] + iparm[16]) / 2**10:.1f} MiB (peak, one factorisation held)")


def main() -> None:
    sys.path.insert(0, str(ROOT))
    from stitchsim.rkpm.linalg import default_backend

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/block_10x10.toml"))
    parser.add_argument("--plan", default="none", choices=("none", "open-loop"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--baseline", action="store_true",
                        help="also run the old solver settings (direct), alternating")
    parser.add_argument("--against", metavar="DIR",
                        help="also run the stitchsim of this checkout, alternating")
    parser.add_argument("--against-env", action="append", default=[], metavar="KEY=VALUE",
                        help="environment of the --against runs (repeatable)")
    parser.add_argument("--spacing", type=float, default=None,
                        help="background spacing (mm); the needle zone's stays")
    parser.add_argument("--threads", type=int, default=None,
                        help="MKL threads of PARDISO (default: linalg.PARDISO_THREADS)")
    parser.add_argument("--memory", action="store_true")
    parser.add_argument("--warm", action="store_true",
                        help="reuse the tissue model after the first run (no set-up), as a "
                             "planner's or a study's later insertions do")
    args = parser.parse_args()
    if args.threads is not None:
        import stitchsim.rkpm.linalg as linalg

        linalg.PARDISO_THREADS = args.threads
    scenario = _scenario(args.scenario, args.spacing)
    if args.baseline and scenario.needle.track_hold != "point":
        # the direct path's tangent has the stiffness's pattern: both at points
        print("--baseline: both runs hold the track at points (needle.track_hold = "
              "\"point\"), which the direct path needs")
        scenario = dataclasses.replace(scenario, needle=dataclasses.replace(
            scenario.needle, track_hold="point"))
    old = dataclasses.replace(scenario, solver=dataclasses.replace(scenario.solver,
                                                                   linear_solver="direct"))
    new_runs, base_runs, other_runs = [], [], []
    for _ in range(args.repeat):
        new_runs.append(run_here(scenario, args.plan, warm=args.warm))
        if args.baseline:
            base_runs.append(run_here(old, args.plan, warm=args.warm))
        if args.against:
            other_runs.append(run_other(args.against, args.scenario, args.plan, args.spacing,
                                        dict(kv.split("=", 1) for kv in args.against_env)))
    print(f"{scenario.name} (plan {args.plan}, spacing {scenario.tissue.spacing_mm} / "
          f"{scenario.tissue.needle_spacing_mm} mm): {new_runs[0].particles} particles, "
          f"solver {default_backend()}")
    new = report(f"new ({scenario.solver.linear_solver})", new_runs)
    if base_runs:
        base = report("baseline (direct, in process)", base_runs)
        print(f"  ratio baseline / new: {base / new:.2f}; exit errors differ by "
              f"{abs(base_runs[0].exit_error_mm - new_runs[0].exit_error_mm):.2e} mm")
    if other_runs:
        other = report(f"against {args.against} {' '.join(args.against_env)}".rstrip(),
                       other_runs)
        print(f"  ratio {args.against} / new: {other / new:.2f}; exit errors differ by "
              f"{abs(other_runs[0].exit_error_mm - new_runs[0].exit_error_mm):.2e} mm")
    if args.memory:
        memory(scenario, args.plan)
        pardiso_memory(scenario)


if __name__ == "__main__":
    main()
