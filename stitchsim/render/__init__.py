"""Off-screen rendering of a stitch with MuJoCo's own OpenGL renderer (video and frames).

Everything here consumes a finished ``InsertionResult`` (in memory or loaded with
``stitchsim.results.load_result``); the physics is never re-run.

Modules, one concept each:

* ``settings``      RenderSettings (size, camera, fps, frames per step, magnify) and the
                    checks of the user's values (InputError)
* ``timeline``      which fractional insertion step every video frame shows
* ``field``         the RKPM displacement at fixed reference points after each step, and
                    its linear interpolation between steps
* ``exit_estimate`` where the needle circle would leave the deformed top surface
* ``arm``           the arm's joint trajectory for a result (mink IK) and its interpolation
* ``colormap``      displacement magnitude -> colour, the colour-scale texture
* ``tissue_mesh``   the deformed tissue block as one MuJoCo mesh updated every frame
* ``markers``       entry, desired exit, actual exit and the needle track as MuJoCo user geoms
* ``camera``        a model camera's view and projection (pixel of a world point)
* ``stitch_view``   one result's scene state at a fractional step
* ``overlay``       text, panel labels and the colour-scale legend (mjr_overlay, mjr_label)
* ``renderer``      the off-screen GL context, MjrContext and scene; draws panels of a frame
* ``video``         PNG frames and H.264 MP4 files (atomic writes), with a progress bar
* ``command``       the ``stitchsim render`` subcommand

OpenGL backend: ``MUJOCO_GL`` is set to ``egl`` here unless it is already set, before
MuJoCo is imported (the robot modules import it); ``select_gl_backend`` switches to
``osmesa`` when asked, which only works before MuJoCo has been imported.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

from stitchsim.errors import InputError

GL_BACKENDS = ("egl", "osmesa")
"""Off-screen OpenGL backends that ``--gl`` accepts."""

DEFAULT_GL_BACKEND = "egl"

os.environ.setdefault("MUJOCO_GL", DEFAULT_GL_BACKEND)


def active_gl_backend() -> str:
    """The OpenGL backend MuJoCo uses (egl, osmesa, glfw, ...), or will use once imported."""
    mujoco = sys.modules.get("mujoco")
    if mujoco is None:
        return os.environ.get("MUJOCO_GL", "")
    module = getattr(getattr(mujoco, "GLContext", None), "__module__", "") or ""
    name = module.rsplit(".", 1)[-1]
    return name if name in ("egl", "osmesa", "glfw", "cgl", "wgl") else (
        f"{os.environ.get('MUJOCO_GL', '')} (unavailable)")


def select_gl_backend(name: str | None) -> str:
    """Make ``name`` MuJoCo's OpenGL backend.

    Args:
        name: "egl" or "osmesa"; None: keep MUJOCO_GL.

    Returns:
        The backend in use (``active_gl_backend``).

    Raises:
        InputError: an unknown backend, MuJoCo already imported with another one (MuJoCo
            reads MUJOCO_GL once, at import), or osmesa without the OSMesa library.
    """
    if name is None:
        return active_gl_backend()
    if name not in GL_BACKENDS:
        raise InputError("select_gl_backend", "name", f"unknown backend {name!r} (choose "
                         f"from {', '.join(GL_BACKENDS)})")
    if "mujoco" in sys.modules:
        current = active_gl_backend()
        if current != name:
            raise InputError("select_gl_backend", "name", f"{name}: MuJoCo was already "
                             f"imported with the {current} backend; set MUJOCO_GL={name} in "
                             "the environment instead")
        return name
    if name == "osmesa" and ctypes.util.find_library("OSMesa") is None:
        raise InputError("select_gl_backend", "name", "osmesa: the OSMesa library "
                         "(libOSMesa) is not installed (e.g. apt-get install libosmesa6)")
    os.environ["MUJOCO_GL"] = name
    return name


def import_mujoco():
    """Import MuJoCo with the selected backend.

    Returns:
        The ``mujoco`` module.

    Raises:
        InputError: one line, if the import fails (a backend whose OpenGL library cannot be
            loaded fails inside ``import mujoco``).
    """
    try:
        import mujoco
    except Exception as exc:
        reason = " ".join(str(exc).split()) or exc.__class__.__name__
        raise InputError(f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}: cannot import MuJoCo "
                         f"with this OpenGL backend ({reason[:200]})") from None
    return mujoco
