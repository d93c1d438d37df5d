"""Measurement: the needle zone under refinement, for the model's variants of the entry.

For each object and needle-zone spacing (``tissue.needle_spacing_mm``, the track zone with
it) it runs the unplanned insertion and prints the exit error, the steps, the particles
and the time, or the failure; with ``--step1`` also the first step's compression beside the
entry: the smallest principal stretch over the cells within 2 mm of the entry, and the
smallest eigenvalue of Saint Venant-Kirchhoff's acoustic tensor on that deformation,
min over unit n of eig Q(n), Q_ik = A_iJkL n_J n_L (over mu: below 0 SVK has lost
ellipticity there, which in uniaxial plane-strain compression happens at the stretch
1/sqrt(3) = 0.577).

Variants (``--variant``, repeatable):

- ``svk``: Saint Venant-Kirchhoff (the default until neo-Hookean replaced it), the entry
  held at its material point;
- ``neo-hookean``: the same moduli, neo-Hookean (the default model);
- ``held``: neo-Hookean, the entry held on its mean over ``needle.entry_hold_radius_mm``
  = the wire's diameter.

    python bench/needle_zone.py [--objects 10x10,5x10,4x10,3x10]
        [--zones 0.625,0.3125,0.15625] [--variant svk --variant held] [--step1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

VARIANTS = {
    "svk": {"tissue.material": "svk"},
    "neo-hookean": {"tissue.material": "neo-hookean"},
    "held": {"tissue.material": "neo-hookean", "needle.entry_hold_radius_mm": "wire"},
}


def variant_scenario(obj: str, zone: float, variant: str):
    from stitchsim.scenario import load_scenario

    scenario = load_scenario(f"scenarios/block_{obj}.toml")
    values = {k: (scenario.needle.wire_diameter_mm if v == "wire" else v)
              for k, v in VARIANTS[variant].items()}
    values["tissue.needle_spacing_mm"] = zone
    values["tissue.track_spacing_mm"] = zone
    return scenario.with_values(**values)


def step1_compression(scenario) -> tuple[float, float]:
    """(smallest principal stretch within 2 mm of the entry, smallest SVK acoustic
    eigenvalue / mu there) after the first step."""
    from stitchsim.insertion.problem import NeedleTissue
    from stitchsim.insertion.stepwise import CommandedPose, StepwiseInsertion
    from stitchsim.rkpm.material import SaintVenantKirchhoff, smallest_acoustic_eigenvalue

    tissue = NeedleTissue(scenario)
    step = StepwiseInsertion(tissue, CommandedPose(tissue.centre0)).advance()
    grad_u = tissue.disc.displacement_gradient(tissue.disc.expand(step.d_free))
    near = np.linalg.norm(tissue.disc.particles - tissue.entry, axis=1) < 2.0
    svk = SaintVenantKirchhoff(scenario.tissue.lam_MPa, scenario.tissue.mu_MPa)
    acoustic = float(smallest_acoustic_eigenvalue(svk, grad_u[near]).min()
                     / scenario.tissue.mu_MPa)
    F = grad_u[near] + np.eye(2)
    stretch = float(np.linalg.svd(F, compute_uv=False)[:, -1].min())
    return stretch, acoustic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default="10x10,5x10,4x10,3x10")
    ap.add_argument("--zones", default="0.625,0.3125,0.15625")
    ap.add_argument("--variant", action="append", choices=sorted(VARIANTS))
    ap.add_argument("--step1", action="store_true",
                    help="also the first step's compression beside the entry")
    args = ap.parse_args()
    from stitchsim.errors import ConvergenceError
    from stitchsim.insertion import simulate

    zones = [float(z) for z in args.zones.split(",")]
    print("variant      object  zone     particles  exit error  steps   time"
          + ("   step 1: stretch  SVK acoustic/mu" if args.step1 else ""), flush=True)
    for variant in args.variant or ["neo-hookean", "held"]:
        for obj in args.objects.split(","):
            for zone in zones:
                scenario = variant_scenario(obj, zone, variant)
                started = time.perf_counter()
                try:
                    result = simulate(scenario)
                    particles = len(result.displacement_field.particles)
                    line = (f"{particles:9d}  {result.exit_error_mm:10.4f}  "
                            f"{len(result.steps):5d}  {time.perf_counter() - started:5.1f}s")
                except ConvergenceError as exc:
                    line = f"failed: {str(exc).split(': ', 1)[1][:150]}"
                if args.step1:
                    try:
                        stretch, acoustic = step1_compression(scenario)
                        line += f"   {stretch:15.4f}  {acoustic:16.4f}"
                    except ConvergenceError:
                        line += "   step 1 failed"
                print(f"{variant:12s} {obj:6s}  {zone:<8g} {line}", flush=True)


if __name__ == "__main__":
    main()
