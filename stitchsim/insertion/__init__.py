"""The needle insertion (the paper's Algorithm 1), quasi-static, in four places:

* ``problem``: the equilibrium of the tissue with the needle track (and any other held
  material points) as pure functions: ``NeedleTissue`` (the model and the needle's
  constants), the constraint sets ``NeedleTrack`` and ``PointHold``,
  ``equilibrium_problem`` -> the Newton ``Linearization``, ``solve_equilibrium``;
* ``state``: the immutable ``InsertionState`` (track, coefficients, multipliers, centre,
  angle, records); undo is keeping the previous state;
* ``loop``: the step, creep, tear and exit policy (``InsertionLoop``), driven by a planner,
  a ``NeedlePath`` (``execute``) or a fixed centre (``simulate``);
* ``summary``: the final state -> ``InsertionResult`` (``result``: the typed results).

The tip search (eq. 10) is ``tip``. Forces: the paper's friction (N/mm) and cutting
force (N) are per object; the 2D model carries forces per mm of thickness, so both are
divided by ``tissue.thickness_mm``. Reported forces are per object again (N).
"""

from stitchsim.insertion.loop import (
    TEAR_DEPTH_FACTOR,
    InsertionLoop,
    PathFollower,
    Planner,
    PlannerContext,
    PlanRun,
    execute,
    simulate,
)
from stitchsim.insertion.problem import NeedleTissue, build_tissue, needle_zones
from stitchsim.insertion.result import DisplacementField, InsertionResult, PlanReport, StepRecord
from stitchsim.insertion.state import InsertionState

__all__ = [
    "TEAR_DEPTH_FACTOR", "DisplacementField", "InsertionLoop", "InsertionResult",
    "InsertionState", "NeedleTissue", "PathFollower", "PlanReport", "PlanRun", "Planner",
    "PlannerContext", "StepRecord", "build_tissue", "execute", "needle_zones", "simulate",
]
