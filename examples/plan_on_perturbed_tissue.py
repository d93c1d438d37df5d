"""Make a plan on the nominal tissue and execute its needle poses on a tissue whose shear
modulus is 30 % higher: the exit error a model error costs an open-loop plan (mm).

    python examples/plan_on_perturbed_tissue.py
"""

from stitchsim import execute, load_scenario, make_plan

nominal = load_scenario("scenarios/block_10x10.toml")
plan = make_plan(nominal)  # the needle poses per step: a NeedlePath
stiffer = nominal.with_values(**{"tissue.mu_MPa": 1.3 * nominal.tissue.mu_MPa})
result = execute(plan, stiffer)
print(f"planned on the nominal tissue, executed on the stiffer one: exit error "
      f"{result.exit_error_mm:.3f} mm, track {result.track_depth_mm:.1f} mm deep")
