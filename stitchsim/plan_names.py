"""The plans ``stitchsim.runner.run_plan`` accepts and their default tolerances.

Kept apart from ``runner`` (which imports the whole insertion stack) so that the command
line builds its ``--plan`` option, and refuses a bad one, without importing the model.
"""

PLANS = ("none", "open-loop", "iterative", "closed-loop")

#: default tolerance (mm) on the exit error of the model a plan was computed (open-loop) or
#: servoed (closed-loop) on: the paper's planned errors are 0.01-0.05 mm. Iterative plans
#: use their own, tighter tolerance (``iterative_tol_mm``).
PLAN_TOL_MM = 0.05
ITERATIVE_TOL_MM = 1e-3
