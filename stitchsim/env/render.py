"""The env's frames: the stitch renderer's frame of the insertion so far.

``stitchsim.render`` draws finished ``InsertionResult``s. Mid-episode the env summarises
the insertion so far into such a result (``summarise`` of the last accepted state) and
draws its last step, with the text and markers of a step in progress (the exit error
shown is the renderer's estimate, the actual exit is not marked); after the exit it draws
the episode's own result.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from stitchsim.insertion.result import InsertionResult, StepRecord
from stitchsim.insertion.stepwise import StepwiseInsertion
from stitchsim.insertion.summary import summarise

#: The needle's turn in the frame drawn at reset (rad): the renderer needs a turning needle.
REST_TURN_RAD = 1e-9


def snapshot_result(insertion: StepwiseInsertion) -> InsertionResult:
    """The insertion so far as a result (its exit fields are placeholders: the desired
    exit), or the insertion's own result once the needle has exited.

    Args:
        insertion: the env's running insertion.

    Returns:
        An ``InsertionResult`` the renderer can draw (at reset: one step of no visible
        motion, the needle turned by ``REST_TURN_RAD``).
    """
    if insertion.result is not None:
        return insertion.result
    loop, state, tissue = insertion.loop, insertion.state, insertion.tissue
    desired = np.array(tissue.scenario.desired_exit_mm, dtype=float)
    if not state.records:
        # at the start: one step of no visible motion (a stitch has 2 poses, and its needle
        # must turn: by REST_TURN_RAD, far below a pixel)
        at_rest = StepRecord(
            step=0, theta_rad=state.theta_rad + tissue.turn * REST_TURN_RAD,
            turn_rad=state.turn_rad,
            centre_mm=state.centre.copy(), tip_reference_mm=tissue.entry.copy(),
            tip_deformed_mm=tissue.entry.copy(), insertion_force_N=0.0,
            needle_force_N=np.zeros(2), needle_moment_Nmm=0.0, newton_iterations=0,
            constraint_violation_mm=0.0,
            grasp_centre_mm=None if loop.grasp is None else loop.grasp.reference_mm.copy())
        state = dataclasses.replace(state, records=(at_rest,),
                                    history=state.history + state.history[-1:])
    grasp = loop.grasp if insertion.state.records else None
    return summarise(tissue, state, desired, False, loop.path(), "env", loop.started,
                     grasp=grasp)


class EnvFrames:
    """Draws (height, width, 3) uint8 frames of a ``StepwiseInsertion``.

    Args:
        width: frame width (px).
        height: frame height (px).
    """

    def __init__(self, width: int, height: int):
        from stitchsim.render.settings import RenderSettings

        self.settings = RenderSettings(width=width, height=height)

    def frame(self, insertion: StepwiseInsertion) -> np.ndarray:
        """The frame of the insertion's current state, (height, width, 3) uint8."""
        from stitchsim.render.renderer import Panel
        from stitchsim.render.video import open_renderer, prepare_views

        result = snapshot_result(insertion)
        prepared = prepare_views([result], self.settings)
        view = prepared.views[0]
        state = view.state_at(float(view.n_steps))
        if insertion.result is None:  # a step in progress, not the end of the stitch
            state = dataclasses.replace(state, final=False, exit_mm=None)
        with open_renderer(prepared, self.settings, titled=False) as renderer:
            image = renderer.render([Panel(view, state, None)])
        return np.ascontiguousarray(image, dtype=np.uint8)

    def close(self) -> None:
        """Nothing is held between frames (each frame opens and closes its GL context)."""
