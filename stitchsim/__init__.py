"""stitchsim: robot-assisted suturing with curved needles.

A meshless RKPM model of hyperelastic soft tissue, a curved-needle/tissue
interaction model and path planning after Heydari Khabbaz & Patriciu (ROBIO
2011), a MuJoCo robot scene with mink inverse kinematics, and off-screen video.
"""

__version__ = "0.1.0"

#: the library's front door: ``stitchsim.simulate(stitchsim.load_scenario(path))``
_PUBLIC = {
    "load_scenario": "stitchsim.scenario",
    "simulate": "stitchsim.insertion",
    "execute": "stitchsim.insertion",
    "make_plan": "stitchsim.planning.planners",
    "run_plan": "stitchsim.planning.runner",
    "NeedlePath": "stitchsim.needle_path",
    "InsertionResult": "stitchsim.insertion",
}
__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    """Load the public functions on first use (``import stitchsim`` stays cheap)."""
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'stitchsim' has no attribute {name!r}")
