"""Meshless RKPM model of hyperelastic soft tissue (neo-Hookean by default, or Saint
Venant-Kirchhoff), 2D plane strain.

Linear-basis reproducing kernel shape functions on a tensor-product cubic
B-spline kernel (``shape``, ``kernel``), stabilized conforming nodal
integration (``integration``), the transformation method for clamped edges and
a total-Lagrangian Newton solver with the consistent tangent (``discretization``,
``solver``). The model knows nothing of needles or robots.
"""

from stitchsim.errors import ConvergenceError
from stitchsim.rkpm.particles import DEFAULT_DILATION_FACTOR, grid_particles, jittered_particles

#: the model's names, imported on first use (``stitchsim.rkpm.material`` and
#: ``stitchsim.rkpm.particles`` stay cheap for the scenario checks)
_FROM_MODEL = ("RKPMModel", "RKPMSolution")

__all__ = [
    "DEFAULT_DILATION_FACTOR",
    "ConvergenceError",
    "RKPMModel",
    "RKPMSolution",
    "grid_particles",
    "jittered_particles",
]


def __getattr__(name: str):
    if name in _FROM_MODEL:
        from stitchsim.rkpm import model

        return getattr(model, name)
    raise AttributeError(f"module 'stitchsim.rkpm' has no attribute {name!r}")
