"""The insertion advanced one step at a time by poses commanded from outside.

``StepwiseInsertion`` runs the library's own insertion loop (``InsertionLoop.steps``) one
accepted step per ``advance`` call; ``CommandedPose`` is the driver it asks for the needle
centre and the grasper's jaws: whatever the caller last set. This is how a learned
controller (``stitchsim.env``) steers the needle; a planner or a ``NeedlePath`` drives the
same loop through ``simulate`` and ``execute``.
"""

from __future__ import annotations

import time
from collections.abc import Generator

import numpy as np

from stitchsim.insertion.grasp import Grasp
from stitchsim.insertion.loop import InsertionLoop
from stitchsim.insertion.problem import NeedleTissue
from stitchsim.insertion.result import InsertionResult
from stitchsim.insertion.state import InsertionState
from stitchsim.rkpm.linalg import single_threaded_openblas


class CommandedPose:
    """A driver that holds the needle centre and the jaws' offset where it is told.

    Attributes:
        centre_mm: (2,) the needle centre O the next step is solved with (tissue plane,
            reference frame of the block, mm).
        grasp_offset_mm: (2,) the jaws' displacement from their reference position (mm);
            ignored without a grasp.
    """

    name = "commanded"
    samples_current_centre = False

    def __init__(self, centre_mm: np.ndarray, grasp_offset_mm: np.ndarray | None = None):
        self.centre_mm = np.array(centre_mm, dtype=float).reshape(2)
        self.grasp_offset_mm = (np.zeros(2) if grasp_offset_mm is None
                                else np.array(grasp_offset_mm, dtype=float).reshape(2))

    def target_theta_rad(self, step: int, turn_rad: float) -> None:
        """None: no commanded angle."""
        return None  # every cut step turns the needle by the nominal step_rad

    def grasp_offset(self, step: int, kind: str, creep_index: int, turn_rad: float
                     ) -> np.ndarray:
        """The commanded jaws' offset, (2,) float, mm, whatever the step."""
        return self.grasp_offset_mm.copy()

    def next_centre(self, context) -> np.ndarray:
        """The commanded centre, (2,) float, mm, whatever the context."""
        return self.centre_mm.copy()

    def report(self) -> None:
        """None: no plan report."""
        return None


class StepwiseInsertion:
    """One insertion on ``tissue``, advanced one accepted step per ``advance`` call.

    Args:
        tissue: the needle-tissue model (may be shared by successive insertions: the loop
            keeps no tissue state).
        driver: chooses the centre (and jaws) inside each step, e.g. a ``CommandedPose``.
        grasp: the held material of a counter-traction run, or None.
        max_steps: the loop's own step limit (None: its default, 2 x the nominal half turn
            + 5).

    Attributes:
        state: the last accepted ``InsertionState`` (step 0: the undeformed tissue).
        result: the ``InsertionResult`` once the needle has exited, else None.
    """

    def __init__(self, tissue: NeedleTissue, driver, grasp: Grasp | None = None,
                 max_steps: int | None = None):
        self.tissue = tissue
        self.loop = InsertionLoop(tissue, driver, None, time.perf_counter(), grasp)
        self._steps: Generator[InsertionState, None, InsertionResult] = self.loop.steps(
            max_steps)
        self.state: InsertionState = tissue.initial_state()
        self.result: InsertionResult | None = None

    @property
    def done(self) -> bool:
        """Whether the needle has exited (``result`` is set)."""
        return self.result is not None

    def advance(self) -> InsertionState | InsertionResult:
        """The next accepted cut or creep step's state, or the result after the exit step.

        The driver is asked for the centre inside this call. After an error, or after the
        exit, the insertion cannot go on.

        Returns:
            The ``InsertionState`` of the step, or the ``InsertionResult`` after the exit.

        Raises:
            InsertionEnded: a physical end, such as the needle leaving the tissue (as
                ``simulate``).
            ConvergenceError: a step failed (as ``simulate``).
            RuntimeError: the insertion has already ended at the exit.
        """
        if self.result is not None:
            raise RuntimeError("the insertion has already ended at the exit")
        with single_threaded_openblas():
            try:
                self.state = next(self._steps)
            except StopIteration as done:
                self.result = done.value
                return self.result
        return self.state
