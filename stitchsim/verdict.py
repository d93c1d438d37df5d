"""What centre motion alone can reach on the paper's objects (the verdict of Table 1).

For each object: the aim rule (Algorithm 2), then, where it misses the tolerance, the
whole-stitch optimiser (``stitch_optimiser``) from its plan; the best exit error, the
insertions used, why the search stopped, and the sensitivity of the exit to the centre
correction along the stitch (d exit / d offset at each knot, mm/mm).

It takes several minutes per thin object, so ``stitchsim demo`` reads the stored verdict
(``VERDICT_FILE``, committed); ``stitchsim centre-verdict --write docs/centre_only_verdict.json``
regenerates it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stitchsim.errors import InputError
from stitchsim.plan_stitch import DEFAULT_TOL_MM, plan_stitch
from stitchsim.pool import map_ordered
from stitchsim.scenario import Scenario

VERDICT_FILE = Path(__file__).resolve().parents[1] / "docs" / "centre_only_verdict.json"
#: Insertions the optimiser may use per object.
VERDICT_INSERTIONS = 24


@dataclass(frozen=True)
class CentreVerdict:
    """Centre-only planning on one object."""

    object: str
    aim_rule_mm: float | None
    best_mm: float | None
    strategy: str
    insertions: int
    stopped: str
    sensitivity: dict[str, float]
    reachable: bool
    tol_mm: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CentreVerdict:
        return cls(**{k: data[k] for k in cls.__dataclass_fields__})

    def text(self) -> str:
        if self.best_mm is None:
            return "centre only: failed"
        if self.reachable:
            return f"reachable by centre motion ({self.strategy}: {self.best_mm:.2g} mm)"
        top = max((abs(v) for v in self.sensitivity.values()), default=0.0)
        return (f"not reachable by centre motion: best {self.best_mm:.2f} mm "
                f"(|d exit / d centre| <= {top:.2f})")


def _verdict_job(job: tuple[str, Scenario, float]) -> CentreVerdict:
    key, scenario, tol = job
    plan = plan_stitch(scenario, tol_mm=tol, grasp=False,
                       centre_insertions=VERDICT_INSERTIONS)
    aim = plan.tried[0]
    opt = next((o for o in plan.tried if o.optimisation is not None), None)
    return CentreVerdict(
        object=key, aim_rule_mm=aim.exit_error_mm, best_mm=plan.chosen.exit_error_mm,
        strategy=plan.chosen.strategy, insertions=plan.insertions,
        stopped=opt.optimisation.stopped if opt else aim.note or "the aim rule meets it",
        sensitivity={} if opt is None else dict(zip(opt.optimisation.parameter_names,
                                                    opt.optimisation.sensitivity,
                                                    strict=True)),
        reachable=plan.met, tol_mm=tol)


def centre_verdicts(scenarios: dict[str, Scenario], tol_mm: float = DEFAULT_TOL_MM,
                    workers: int | None = None,
                    progress: Callable[[int, int, str], None] | None = None
                    ) -> list[CentreVerdict]:
    """The verdict for each object, on ``workers`` processes."""
    jobs = [(key, s, tol_mm) for key, s in scenarios.items()]
    return list(map_ordered(_verdict_job, jobs, workers, progress))


def read_verdicts(path: str | Path = VERDICT_FILE) -> dict[str, CentreVerdict]:
    """The stored verdicts by object; {} if the file does not exist."""
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
        return {row["object"]: CentreVerdict.from_dict(row) for row in data["objects"]}
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: damaged verdict file ({exc.__class__.__name__})") from None
