"""Run one scenario unplanned and planned, and print the exit errors (mm).

    python examples/run_scenario.py [scenarios/block_10x10.toml]
"""

import sys

from stitchsim import load_scenario, simulate
from stitchsim.planning.planners import OpenLoopPlanner

scenario = load_scenario(sys.argv[1] if len(sys.argv) > 1 else "scenarios/block_10x10.toml")
unplanned = simulate(scenario)
planned = simulate(scenario, OpenLoopPlanner())
print(f"{scenario.name}: unplanned {unplanned.exit_error_mm:.4f} mm, "
      f"planned {planned.exit_error_mm:.4f} mm, {len(planned.steps)} steps")
