"""Exceptions shared across stitchsim."""

from __future__ import annotations


class StitchsimError(Exception):
    """Base class of stitchsim's own errors."""


class InputError(StitchsimError, ValueError):
    """Bad user input (scenario file, CLI argument, library parameter): one line, CLI exit 2.

    ``InputError(source, field, problem)`` carries where the input came from and what is
    wrong with it; ``str()`` is the one line ``SOURCE: FIELD: PROBLEM`` (``SOURCE: PROBLEM``
    when there is no field), e.g. ``scenarios/x.toml: tissue.height_mm: must be > 0, got
    -3.0`` or ``run_plan: noise_mm: must be >= 0, got -1.0``.

    Args:
        source: as the attribute; given alone, ``InputError("one line")``, it is the
            whole message (the problem, with no source or field).
        field: as the attribute.
        problem: as the attribute.

    Raises:
        TypeError: a field without a problem, or no problem at all.

    Attributes:
        source: the file path, or the library function / CLI option whose argument is bad
            (None for a message given whole, ``InputError("one line")``).
        field: dotted field path inside the source (``tissue.height_mm``), or the
            parameter name of a library function (``noise_mm``); None if the whole source
            is meant.
        problem: what is wrong, e.g. ``must be > 0, got -3.0``.

    Library modules name their parameter (``source="run_plan", field="noise_mm"``); only
    ``stitchsim.cli`` words errors as command-line flags (``--noise-mm``).
    """

    def __init__(self, source: str | None, field: str | None = None,
                 problem: str | None = None) -> None:
        if problem is None:
            if field is not None:
                raise TypeError("InputError(source, field, problem): give the problem")
            source, problem = None, source  # one finished line, InputError("...")
        if problem is None:
            raise TypeError("InputError needs a problem")
        self.source = source
        self.field = field
        self.problem = problem
        super().__init__(source, field, problem)

    def __str__(self) -> str:
        return ": ".join(p for p in (self.source, self.field, self.problem) if p)

    def __reduce__(self):  # pickles through process pools with its attributes
        return (type(self), (self.source, self.field, self.problem))

    def relocated(self, source: str | None = None, field: str | None = None,
                  problem: str | None = None) -> InputError:
        """A copy with some of source, field and problem replaced.

        Args:
            source: the new source (None: keep this one's).
            field: the new field (None: keep).
            problem: the new problem (None: keep).

        Returns:
            The new ``InputError``.
        """
        return InputError(self.source if source is None else source,
                          self.field if field is None else field,
                          self.problem if problem is None else problem)


class ConvergenceError(StitchsimError, RuntimeError):
    """A nonlinear solve did not converge; the message says where and why (CLI exit 1)."""


class InsertionEnded(ConvergenceError):
    """The insertion ended for a physical reason, not a numerical failure: the needle left
    the tissue (through a side, the bottom, or at the entry) or never reached the exit.

    ``outcome`` names it (one of ``INSERTION_OUTCOMES``); the message says where.

    Args:
        outcome: one of ``INSERTION_OUTCOMES`` ("left_tissue", "exit_not_reached").
        message: where and why, in words.

    Raises:
        ValueError: ``outcome`` is not one of ``INSERTION_OUTCOMES``.
    """

    def __init__(self, outcome: str, message: str) -> None:
        if outcome not in INSERTION_OUTCOMES:
            raise ValueError(f"outcome must be one of {INSERTION_OUTCOMES}, got {outcome!r}")
        self.outcome = outcome
        super().__init__(message)

    def __reduce__(self):  # picklable across the process pool
        return (InsertionEnded, (self.outcome, str(self)))


#: Physical ends of an insertion other than the exit (``InsertionEnded.outcome``).
INSERTION_OUTCOMES = ("left_tissue", "exit_not_reached")


def outcome_of(exc: BaseException) -> str:
    """A failed run's end for a study: the physical outcome of an ``InsertionEnded``, else
    ``"numerical_failure"`` (a solve that did not converge: a defect to fix, not a result).
    Runs that give a result end as their ``InsertionResult.end_reason``.

    Args:
        exc: the exception the run raised.

    Returns:
        ``exc.outcome`` for an ``InsertionEnded``, else "numerical_failure".
    """
    return exc.outcome if isinstance(exc, InsertionEnded) else "numerical_failure"
