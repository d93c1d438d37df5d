"""How much a wrong tissue model costs: exit errors when the true tissue differs.

True tissues are drawn by Latin hypercube sampling (``scipy.stats.qmc``, fixed seed) with
lambda, mu, friction, cutting force and thickness each off by up to +-spread (relative).
On each: ``none`` (unplanned), ``open-loop`` (the nominal plan's needle poses executed on
the true tissue, as in the paper's experiments) and ``closed-loop`` (servo on the measured
exit marker). With a ``grasp`` (counter-traction) the open-loop plan is made with it and
executed with its grasp poses, and the closed loop servos with the grasp holding the true
tissue; ``none`` stays the needle alone (the baseline).
Runs are independent and go to the process pool (``stitchsim.pool``) on the local cores.
A figure's resolution error is its difference to the same study on the next finer model
(``resolution_errors``; ``stitchsim robustness --refine spacings``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stitchsim.config import check_number
from stitchsim.errors import ConvergenceError, InputError, outcome_of
from stitchsim.insertion import InsertionResult, execute, simulate
from stitchsim.insertion.result import count_ends
from stitchsim.needle_path import NeedlePath
from stitchsim.planning.planners import ClosedLoopPlanner, OpenLoopPlanner
from stitchsim.planning.runner import PERTURBABLE, perturbed
from stitchsim.pool import map_ordered
from stitchsim.resolution import resolution_error_mm
from stitchsim.scenario import GraspSpec, Scenario

STRATEGIES = ("none", "open-loop", "closed-loop")
PARAMETERS = tuple(PERTURBABLE)  # lam, mu, friction, cutting, thickness
#: Most true tissues a study may draw (each costs three simulations).
MAX_SAMPLES = 100_000


def sample_perturbations(samples: int, spread: float, seed: int = 0) -> np.ndarray:
    """(samples, 5) relative changes in [-spread, spread], Latin hypercube.

    Args:
        samples: rows to draw, 1 .. ``MAX_SAMPLES``.
        spread: the largest relative change, dimensionless, in [0, 1).
        seed: the sampler's seed, >= 0.

    Returns:
        (samples, 5) float, dimensionless: relative changes, columns in the order of
        ``PARAMETERS``.

    Raises:
        InputError: a bad ``samples``, ``spread`` or ``seed``.
    """
    check_number(samples, "sample_perturbations", "samples", integer=True, ge=1,
                 le=MAX_SAMPLES)
    check_number(spread, "sample_perturbations", "spread", ge=0, lt=1)
    check_number(seed, "sample_perturbations", "seed", integer=True, ge=0)
    from scipy.stats import qmc  # SciPy's statistics: slow to import, only needed here

    unit = qmc.LatinHypercube(d=len(PARAMETERS), seed=seed).random(samples)
    return spread * (2.0 * unit - 1.0)


@dataclass
class SampleResult:
    """One true tissue: per strategy the exit error (None if the run gave no result), what
    ended it (one of ``END_REASONS``: ``"exit"``, ``"tear"``, ``"left_tissue"``,
    ``"exit_not_reached"`` or ``"numerical_failure"``, a solve that failed) and, for the runs
    that did not end in an exit, why.

    ``fallbacks``: the strategies whose Saint Venant-Kirchhoff run had no equilibrium and
    were run again with the neo-Hookean law (same Lame parameters), with SVK's failure.

    Attributes:
        index: the sample's row in the draw.
        changes: relative change by ``PARAMETERS`` name, dimensionless.
        errors_mm: exit error by strategy, mm (None: no result).
        failures: by strategy, why a run did not end in an exit.
        outcomes: by strategy, what ended the run (``END_REASONS``).
        fallbacks: see above.
    """

    index: int
    changes: dict[str, float]
    errors_mm: dict[str, float | None]
    failures: dict[str, str] = field(default_factory=dict)
    outcomes: dict[str, str] = field(default_factory=dict)
    fallbacks: dict[str, str] = field(default_factory=dict)
    #: the strategies whose grasp force went over the force limit, with the line saying so
    over_force_limit: dict[str, str] = field(default_factory=dict)


def _run_sample(args) -> SampleResult:
    index, nominal, path, changes, noise_mm, grasp = args
    true = perturbed(nominal, changes)
    result = SampleResult(index, changes, {})

    def runs(tissue: Scenario) -> dict[str, Callable[[], InsertionResult]]:
        grasped = dataclasses.replace(tissue, grasp=grasp)
        return {
            "none": lambda: simulate(tissue),
            "open-loop": lambda: execute(path, tissue, name="open-loop"),
            "closed-loop": lambda: simulate(grasped, ClosedLoopPlanner(
                noise_mm=noise_mm, seed=index)),
        }

    def record(name: str, run: InsertionResult) -> None:
        result.errors_mm[name] = run.exit_error_mm
        result.outcomes[name] = run.end_reason
        if run.end_reason != "exit":
            result.failures[name] = run.end_message
        if run.force_limit_exceeded:
            result.over_force_limit[name] = run.force_limit_exceeded

    svk, fallback = runs(true), None
    for name, run in svk.items():
        try:
            record(name, run())
            continue
        except ConvergenceError as exc:
            failure = exc
        if outcome_of(failure) == "numerical_failure" and true.tissue.material == "svk":
            # SVK softens in compression and can have no equilibrium under the cutting load
            # (its energy allows det F -> 0 at a finite load): the same tissue, neo-Hookean
            result.fallbacks[name] = str(failure)
            if fallback is None:
                fallback = runs(true.with_values(**{"tissue.material": "neo-hookean"}))
            try:
                record(name, fallback[name]())
                continue
            except ConvergenceError as exc:
                failure = exc
        result.errors_mm[name] = None
        result.failures[name] = str(failure)
        result.outcomes[name] = outcome_of(failure)
    return result


@dataclass
class RobustnessStudy:
    """What ``robustness`` found.

    Attributes:
        scenario: the nominal scenario's name.
        spread: the largest relative change of each parameter, dimensionless.
        seed: the draw's seed.
        noise_mm: the closed loop's measurement noise (standard deviation), mm.
        nominal_plan_error_mm: the open-loop plan's exit error on the nominal model, mm.
        samples: one ``SampleResult`` per true tissue, in draw order.
    """

    scenario: str
    spread: float
    seed: int
    noise_mm: float
    nominal_plan_error_mm: float
    samples: list[SampleResult]
    #: counter-traction of the planned strategies (None: the needle alone)
    grasp: GraspSpec | None = None
    #: the nominal plan's grasp force over the force limit (the line saying so), or None
    nominal_plan_over_limit: str | None = None

    def summary(self) -> dict[str, dict[str, float | int | dict[str, int]]]:
        """Per strategy: median / 90th percentile / worst exit error (mm) of the runs that
        reached the surface (ended in an exit or a tear), ``runs`` (how many), ``ends`` (how
        many runs ended each way, ``count_ends``: exits, tears, left-tissue ends, exits not
        reached and numerical failures apart; a numerical failure is a defect, not a
        result, and its exit error, if any, is not among the statistics), ``failed`` (the
        numerical failures) and ``neo_hookean_fallbacks`` (runs whose SVK tissue had no
        equilibrium, run again neo-Hookean; their errors are among the runs')."""
        out = {}
        for s in STRATEGIES:
            values = np.array(list(self.counted(s).values()))
            ends = count_ends(r.outcomes.get(s, "numerical_failure") for r in self.samples)
            counts: dict[str, float | int | dict[str, int]] = {
                "runs": len(values), "ends": ends, "failed": ends["numerical_failure"],
                "neo_hookean_fallbacks": sum(1 for r in self.samples if s in r.fallbacks),
                "over_force_limit": sum(1 for r in self.samples if s in r.over_force_limit)}
            if len(values):
                counts = {"median_mm": float(np.median(values)),
                          "p90_mm": float(np.percentile(values, 90)),
                          "worst_mm": float(values.max()), **counts}
            out[s] = counts
        return out

    def counted(self, strategy: str) -> dict[int, float]:
        """Sample index -> exit error (mm) of ``strategy``'s runs that count in ``summary``
        (an exit or a tear with an exit error), in draw order."""
        return {r.index: r.errors_mm[strategy] for r in self.samples
                if r.outcomes.get(strategy) in ("exit", "tear")
                and r.errors_mm.get(strategy) is not None}

    def to_dict(self) -> dict:
        """The study as JSON-ready data: parameters, ``summary()`` and every sample."""
        return {
            "scenario": self.scenario, "spread": self.spread, "seed": self.seed,
            "noise_mm": self.noise_mm, "parameters": list(PARAMETERS),
            "nominal_plan_error_mm": self.nominal_plan_error_mm,
            "nominal_plan_over_limit": self.nominal_plan_over_limit,
            "grasp": None if self.grasp is None else {
                "position_mm": self.grasp.position_mm, "width_mm": self.grasp.width_mm,
                "pull_mm": list(self.grasp.pull_mm)},
            "summary": self.summary(),
            "samples": [{"index": r.index, "changes": r.changes, "errors_mm": r.errors_mm,
                         "outcomes": r.outcomes,
                         **({"svk_failures": r.fallbacks} if r.fallbacks else {}),
                         **({"over_force_limit": r.over_force_limit}
                            if r.over_force_limit else {}),
                         **({"failures": r.failures} if r.failures else {})}
                        for r in self.samples],
        }


def robustness(scenario: Scenario, samples: int = 16, spread: float = 0.3, seed: int = 0,
               noise_mm: float = 0.0, workers: int | None = None,
               progress: Callable[[int, int, str], None] | None = None,
               grasp: GraspSpec | None = None) -> RobustnessStudy:
    """Exit-error distribution of none / open-loop / closed-loop over perturbed true
    tissues (the plans made on ``scenario``, executed on each true tissue).

    Args:
        scenario: the nominal model.
        samples: true tissues drawn (``sample_perturbations``, Latin hypercube).
        spread: each parameter (``PARAMETERS``) scaled by 1 + c, |c| <= spread.
        seed: the draw's seed (the same seed, the same study).
        noise_mm: closed loop: standard deviation of the marker measurement (mm).
        workers: processes (None: the cores).
        progress: called as ``progress(done, total, message)`` after each sample.
        grasp: the planned strategies with these forceps (default the scenario's).

    Returns:
        The ``RobustnessStudy``: per sample and strategy the exit error (mm) and how the
        insertion ended (``summary()``: medians, 90th percentiles, worst cases, ends). A
        sample's run that raises is recorded as its outcome, not raised.

    Raises:
        InputError: a bad ``samples``, ``spread`` or ``seed``.
        ConvergenceError: the open-loop plan on the nominal model failed
            (``InsertionEnded`` where it ended physically).
    """
    changes = sample_perturbations(samples, spread, seed)
    grasp = grasp if grasp is not None else scenario.grasp
    nominal = dataclasses.replace(scenario, grasp=None)
    plan = simulate(dataclasses.replace(scenario, grasp=grasp), OpenLoopPlanner())
    path: NeedlePath = plan.path
    jobs = [(i, nominal, path, dict(zip(PARAMETERS, map(float, row), strict=True)),
             noise_mm, grasp) for i, row in enumerate(changes)]
    results = list(map_ordered(_run_sample, jobs, workers, progress))
    return RobustnessStudy(scenario.name, spread, seed, noise_mm, plan.exit_error_mm, results,
                           grasp, plan.force_limit_exceeded)


#: The statistics of ``RobustnessStudy.summary`` that carry a resolution error.
STATISTICS = ("median_mm", "p90_mm", "worst_mm")


def resolution_errors(study: RobustnessStudy, finer: RobustnessStudy
                      ) -> dict[str, dict[str, float | int | None]]:
    """Per strategy, each statistic's |value - the same on the next finer model| (mm), and
    the change of each true tissue's own exit error.

    A statistic's resolution error is taken only where the same true tissues count at both
    resolutions (else None: a run that failed on one model only changes the sample the
    statistic is over, not just its resolution).

    Args:
        study: the study at the scenario's resolution.
        finer: the same study (samples, spread, seed, noise, grasp) on the finer model.

    Returns:
        strategy -> ``<statistic>_resolution_error_mm`` for each of ``STATISTICS`` (mm or
        None), ``paired_runs`` (the true tissues that count at both resolutions) and
        ``sample_resolution_error_median_mm`` / ``sample_resolution_error_max_mm`` (the
        median and largest |e_i - e_i'| over them, mm; None without any).

    Raises:
        ValueError: the two studies are not of the same true tissues.
    """
    if (study.spread, study.seed, len(study.samples)) != (finer.spread, finer.seed,
                                                          len(finer.samples)):
        raise ValueError("the finer study is not of the same true tissues")
    here, there = study.summary(), finer.summary()
    out: dict[str, dict[str, float | int | None]] = {}
    for s in STRATEGIES:
        a, b = study.counted(s), finer.counted(s)
        same = a.keys() == b.keys() and bool(a)
        errors: dict[str, float | int | None] = {
            f"{stat.removesuffix('_mm')}_resolution_error_mm":
                resolution_error_mm(here[s][stat], there[s][stat]) if same else None
            for stat in STATISTICS}
        paired = np.array([abs(a[i] - b[i]) for i in sorted(a.keys() & b.keys())])
        errors["paired_runs"] = len(paired)
        errors["sample_resolution_error_median_mm"] = (float(np.median(paired))
                                                       if len(paired) else None)
        errors["sample_resolution_error_max_mm"] = (float(paired.max())
                                                    if len(paired) else None)
        out[s] = errors
    return out


def plot_robustness(study: RobustnessStudy, path: str) -> None:
    """Exit error against each parameter's error, one panel per parameter (matplotlib).

    Args:
        study: the study to plot.
        path: the PNG file to write (atomically).

    Raises:
        InputError: matplotlib is not installed.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("plot_robustness", "path",
                         "needs matplotlib: pip install 'stitchsim[plot]'") from None
    from stitchsim.results import atomic_write_bytes

    fig, axes = plt.subplots(1, len(PARAMETERS), figsize=(4 * len(PARAMETERS), 3.6),
                             sharey=True)
    colours = {"none": "tab:red", "open-loop": "tab:orange", "closed-loop": "tab:green"}
    for ax, name in zip(axes, PARAMETERS, strict=True):
        for strategy in STRATEGIES:
            xs = [100 * r.changes[name] for r in study.samples
                  if r.errors_mm.get(strategy) is not None]
            ys = [r.errors_mm[strategy] for r in study.samples
                  if r.errors_mm.get(strategy) is not None]
            ax.scatter(xs, ys, s=14, color=colours[strategy], label=strategy)
        ax.set_xlabel(f"{name} error (%)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("exit error (mm)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{study.scenario}: true tissue off by up to +-{100 * study.spread:.0f} %")
    fig.tight_layout()
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
