"""Can the Panda execute the 10x10 open-loop plan? IK along the stitch, a dynamic replay
with the tissue's load on the needle, and the verdict.

    python examples/feasibility_check.py
"""

from stitchsim import load_scenario, simulate
from stitchsim.planning.planners import OpenLoopPlanner
from stitchsim.robot.feasibility import check_result_feasibility, feasibility_report_lines

result = simulate(load_scenario("scenarios/block_10x10.toml"), OpenLoopPlanner())
report, trajectory = check_result_feasibility(result)
print("\n".join(feasibility_report_lines(report)[:4]))
print(f"{len(trajectory.q)} joint waypoints, verdict {report.verdict}")
