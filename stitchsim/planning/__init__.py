"""Planning: where the needle centre (and the forceps) must go during a stitch.

- ``planners``: the per-step planners (the paper's Algorithm 2 as the aim rule, iterative
  shooting, closed loop) and ``make_plan``;
- ``stitch_optimiser``: the whole-stitch optimiser of the centre path;
- ``plan_stitch``: centre motion, the optimiser and counter-traction tried in turn;
- ``runner``: a scenario run under a named plan (the entry point the CLI, the renderer and
  the studies share); ``names``: the plan names, importable without the model.

The submodules are imported where used (``import stitchsim.planning`` loads nothing).
"""
