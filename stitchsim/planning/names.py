"""The plans ``stitchsim.planning.runner.run_plan`` accepts and the default tolerances of plans.

Kept apart from ``runner`` and ``plan_stitch`` (which import the whole insertion stack) so
that the command line builds its options, and refuses a bad one, without importing the
model.
"""

PLANS = ("none", "open-loop", "iterative", "closed-loop")

#: default tolerance (mm) on the exit error of the model a plan was computed (open-loop) or
#: servoed (closed-loop) on: the paper's planned errors are 0.01-0.05 mm. Iterative plans
#: use their own, tighter tolerance (``iterative_tol_mm``).
PLAN_TOL_MM = 0.05
ITERATIVE_TOL_MM = 1e-3
#: default exit-error tolerance (mm) of ``stitchsim.planning.plan_stitch.plan_stitch``.
STITCH_TOL_MM = 0.05
