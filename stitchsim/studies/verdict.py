"""What centre motion alone can reach on the paper's objects (the verdict of Table 1).

For each object: the aim rule (Algorithm 2), then, where it misses the tolerance, the
whole-stitch optimiser (``stitch_optimiser``) from its plan; the best exit error, the
insertions used, why the search stopped, and the sensitivity of the exit to the centre
correction along the stitch (d exit / d offset at each knot, mm/mm).

It runs up to ``VERDICT_INSERTIONS`` insertions per object, so ``stitchsim demo`` reads the
stored verdict (``VERDICT_FILE``, committed);
``stitchsim centre-verdict --write docs/centre_only_verdict.json`` regenerates it. Each
stored verdict carries the key of what it was computed on (``verdict_key``: the scenario's
content hash, its resolution and the model revision); a reader is given it only for a
scenario with the same key, never by object name alone.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stitchsim import __version__
from stitchsim.errors import InputError
from stitchsim.insertion import InsertionResult
from stitchsim.planning.plan_stitch import DEFAULT_TOL_MM, plan_stitch
from stitchsim.planning.stitch_optimiser import ran_out_of_budget
from stitchsim.pool import map_ordered
from stitchsim.scenario import Scenario, physics_digest

VERDICT_FILE = Path(__file__).resolve().parents[2] / "docs" / "centre_only_verdict.json"
#: Insertions the optimiser may use per object.
VERDICT_INSERTIONS = 48
#: What a verdict keeps of its best plan's ``TissueLoad``.
TISSUE_LOAD_FIELDS = ("peak_displacement_mm", "max_principal_stretch", "peak_needle_force_N")
#: Bumped whenever a change of the code moves the model's numbers (a stored verdict of an
#: older revision is refused; a change of a scenario field, its default included, changes
#: ``physics_digest`` instead): 2 = the consistent RK basis, eq. 10's root never the
#: starting guess; 3 = a track held over the wire finds, reports and aims the exit on the
#: surface as the needle holds it.
MODEL_REVISION = 3


def verdict_key(scenario: Scenario) -> dict[str, Any]:
    """What a verdict was computed on: the scenario's ``physics_digest`` (tissue, needle,
    bite, solver, grasp; not its name, description or robot), its
    resolution (particle spacing, needle-zone spacing, step angle) and the code version
    with ``MODEL_REVISION``.

    Args:
        scenario: the object's scenario.

    Returns:
        {"scenario_sha256", "spacing_mm" (mm), "needle_spacing_mm" (mm), "step_rad" (rad),
        "code_version"}.
    """
    return {"scenario_sha256": physics_digest(scenario),
            "spacing_mm": scenario.tissue.spacing_mm,
            "needle_spacing_mm": scenario.tissue.needle_spacing_mm,
            "step_rad": scenario.needle.step_rad,
            "code_version": f"{__version__}+model{MODEL_REVISION}"}


def key_mismatch(stored: dict[str, Any] | None, wanted: dict[str, Any]) -> str | None:
    """Why a verdict stored with key ``stored`` is not the one for ``wanted``, or None.

    Args:
        stored: the stored verdict's ``verdict_key`` (None: stored without one).
        wanted: ``verdict_key`` of the scenario the verdict is wanted for.

    Returns:
        One phrase naming the first field that differs, or None if the keys match.
    """
    if stored is None:
        return "stored without the key of its scenario (an older file)"
    for name in ("code_version", "spacing_mm", "needle_spacing_mm", "step_rad",
                 "scenario_sha256"):
        if stored.get(name) != wanted[name]:
            return f"stored for {name} {stored.get(name)!r}, not {wanted[name]!r}"
    return None


def _finite(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


#: What each stored field of a CentreVerdict must be.
_VERDICT_TYPES: dict[str, Callable[[Any], bool]] = {
    "object": lambda v: isinstance(v, str),
    "aim_rule_mm": lambda v: v is None or (_finite(v) and v >= 0),
    "best_mm": lambda v: v is None or (_finite(v) and v >= 0),
    "strategy": lambda v: isinstance(v, str),
    "insertions": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
    "stopped": lambda v: isinstance(v, str),
    "sensitivity": lambda v: isinstance(v, dict) and all(
        isinstance(k, str) and _finite(x) for k, x in v.items()),
    "reachable": lambda v: isinstance(v, bool),
    "tol_mm": lambda v: _finite(v) and v > 0,
}


@dataclass(frozen=True)
class CentreVerdict:
    """Centre-only planning on one object.

    Attributes:
        object: the object's name ("10x10", ...).
        aim_rule_mm: the aim rule's exit error, mm (None: it failed).
        best_mm: the best exit error of centre motion, mm (None: every strategy failed).
        strategy: the strategy that gave ``best_mm``.
        insertions: insertions used in all.
        stopped: why the search stopped, in words.
        sensitivity: d exit / d offset at each knot by parameter name, mm/mm (empty
            without the optimiser).
        reachable: ``best_mm`` meets ``tol_mm``.
        tol_mm: the exit error that counts as reached, mm.
        tissue_load: what the best plan does to the tissue (``TISSUE_LOAD_FIELDS``: peak
            displacement mm, largest principal stretch, peak needle force N); None in files
            written before it.
    """

    object: str
    aim_rule_mm: float | None
    best_mm: float | None
    strategy: str
    insertions: int
    stopped: str
    sensitivity: dict[str, float]
    reachable: bool
    tol_mm: float
    #: what it was computed on (``verdict_key``); None in files written before the key
    key: dict[str, Any] | None = None
    tissue_load: dict[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The verdict's fields, key included, as a dict (``from_dict`` reads it)."""
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CentreVerdict:
        """The verdict stored as ``data``; ValueError naming the field whose value is not of
        its type (so a damaged file is refused when read, not when printed).

        Args:
            data: one stored verdict (``to_dict``).

        Returns:
            The ``CentreVerdict``.

        Raises:
            KeyError: a field is missing.
            ValueError: a field's value is not of its type.
        """
        values = {k: data[k] for k in cls.__dataclass_fields__
                  if k not in ("key", "tissue_load")}
        for name, value in values.items():
            if not _VERDICT_TYPES[name](value):
                raise ValueError(f"{values.get('object', '?')}: {name}: {value!r}")
        key, load = data.get("key"), data.get("tissue_load")
        if key is not None and not isinstance(key, dict):
            raise ValueError(f"{values['object']}: key: {key!r}")
        if load is not None and not (isinstance(load, dict) and set(load) == set(
                TISSUE_LOAD_FIELDS) and all(_finite(x) for x in load.values())):
            raise ValueError(f"{values['object']}: tissue_load: {load!r}")
        return cls(**values, key=key, tissue_load=load)

    def text(self) -> str:
        """One line: reachable or not by centre motion, with the best error (mm)."""
        if self.best_mm is None:
            return "centre only: failed"
        drag = ""
        if self.tissue_load is not None and self.strategy != "centre only, aim rule":
            drag = (f", peak displacement {self.tissue_load['peak_displacement_mm']:.0f} mm, "
                    f"needle force {self.tissue_load['peak_needle_force_N']:.1f} N")
        if self.reachable:
            return (f"reachable by centre motion ({self.strategy}: {self.best_mm:.2g} mm"
                    f"{drag})")
        top = max((abs(v) for v in self.sensitivity.values()), default=0.0)
        if ran_out_of_budget(self.stopped):  # the optimiser was still improving
            return (f"not reached by centre motion in {self.insertions} insertions: best "
                    f"{self.best_mm:.2f} mm (|d exit / d centre| <= {top:.2f}{drag})")
        return (f"not reachable by centre motion: best {self.best_mm:.2f} mm "
                f"(|d exit / d centre| <= {top:.2f}{drag})")


def _verdict_job(job: tuple[str, Scenario, float]) -> CentreVerdict:
    key, scenario, tol = job
    # at the scenario's resolution: Table 1 --refine gives the plans' resolution errors
    plan = plan_stitch(scenario, tol_mm=tol, grasp=False, check=None,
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
        reachable=plan.met, tol_mm=tol, key=verdict_key(scenario),
        tissue_load=_load_of(plan.chosen.result))


def _load_of(result: InsertionResult | None) -> dict[str, float] | None:
    load = None if result is None or result.tissue_load is None else result.tissue_load.to_dict()
    return None if load is None else {name: load[name] for name in TISSUE_LOAD_FIELDS}


def centre_verdicts(scenarios: dict[str, Scenario], tol_mm: float = DEFAULT_TOL_MM,
                    workers: int | None = None,
                    progress: Callable[[int, int, str], None] | None = None
                    ) -> list[CentreVerdict]:
    """What centre motion alone reaches on each object (the aim rule, then the whole-stitch
    optimiser where it misses).

    Args:
        scenarios: the objects by name.
        tol_mm: the exit error that counts as reached (mm).
        workers: processes (None: the cores).
        progress: called as ``progress(done, total, message)`` after each object.

    Returns:
        One ``CentreVerdict`` per object, keyed to its scenario (``verdict_key``).
    """
    jobs = [(key, s, tol_mm) for key, s in scenarios.items()]
    return list(map_ordered(_verdict_job, jobs, workers, progress))


def read_verdicts(path: str | Path, scenarios: dict[str, Scenario]
                  ) -> tuple[dict[str, CentreVerdict], list[str]]:
    """The stored verdicts of ``scenarios`` (object -> scenario) whose key is the
    scenario's (``verdict_key``), and one line for each stored verdict refused (another
    scenario, resolution or model revision). ({}, []) if the file does not exist.

    Args:
        path: the verdict file (JSON, ``VERDICT_FILE``).
        scenarios: object name -> its scenario.

    Returns:
        (the accepted verdicts by object, one line per refused verdict).

    Raises:
        InputError: the file is not a verdict file (naming it).
    """
    path = Path(path)
    if not path.is_file():
        return {}, []
    try:
        data = json.loads(path.read_text())
        stored = {row["object"]: CentreVerdict.from_dict(row) for row in data["objects"]}
    except (KeyError, TypeError, ValueError, AttributeError, OSError) as exc:
        raise InputError(f"{path}: damaged verdict file ({exc.__class__.__name__}: "
                         f"{' '.join(str(exc).split())[:200]})") from None
    found, refused = {}, []
    for name, scenario in scenarios.items():
        verdict = stored.get(name)
        if verdict is None:
            continue
        why = key_mismatch(verdict.key, verdict_key(scenario))
        if why is None:
            found[name] = verdict
        else:
            refused.append(f"{path}: {name}: centre-only verdict not used: {why} "
                           f"(regenerate it: stitchsim centre-verdict)")
    return found, refused
